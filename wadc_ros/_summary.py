"""Run summaries: damping and settling time of the interarea oscillation, counters, latencies.

:func:`oscillation_metrics` fits damped sinusoids with the matrix pencil method
(:func:`wadc.grid.dominant_mode`) and picks the dominant mode in the interarea band
(0.1-1.0 Hz by default) of a post-disturbance signal such as ``P_16_17``; :func:`summarize`
combines the node results of a run into one dictionary and :func:`format_summary` prints it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from wadc.grid import FIT_ERROR_LIMIT, dominant_mode, settling_time

__all__ = ["BREAKDOWN", "format_summary", "latency_breakdown", "oscillation_metrics", "summarize"]


def oscillation_metrics(
    t: Sequence[float],
    y: Sequence[float],
    t_start: float,
    band_hz: tuple[float, float] = (0.1, 1.0),
    settle_band: float = 0.05,
) -> dict[str, Any]:
    """Damping, frequency and settling time of the dominant interarea oscillation.

    Parameters
    ----------
    t, y : sequence of float
        Times (s) and signal values (for example ``P_16_17``, pu).
    t_start : float
        Start of the fit window (s), e.g. 0.5 s after the fault is cleared.
    band_hz : tuple of float
        Interarea frequency band (Hz).
    settle_band : float
        Settling band, as a fraction of the largest deviation after ``t_start``.

    Returns
    -------
    dict
        ``freq_hz``, ``damping`` (ratio), ``amplitude``, ``fit_error`` (relative RMS error of
        the matrix-pencil fit, see :class:`wadc.grid.RingdownMode`) and ``settling_time_s``
        (after ``t_start``; ``None`` when the signal never stays in the band), ``rms`` of the
        deviation.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    sel = (t >= t_start - 1e-9) & np.isfinite(y)
    t, y = t[sel], y[sel]
    out: dict[str, Any] = {"freq_hz": None, "damping": None, "amplitude": None, "fit_error": None}
    if len(t) < 16:
        return {**out, "settling_time_s": None, "rms": None}
    dt = float(np.median(np.diff(t)))
    # decimate to about 10 samples per second: the pencil stays well conditioned
    step = max(1, int(round(0.1 / dt)))
    md = dominant_mode(t[::step], y[::step], band_hz=band_hz)
    if md is not None:
        out = {
            "freq_hz": md.freq_hz,
            "damping": md.damping,
            "amplitude": md.amplitude,
            "fit_error": md.fit_error,
        }
    settle = settling_time(t, y, band=settle_band, t0=t_start)
    out["settling_time_s"] = None if math.isinf(settle) else settle
    out["rms"] = float(np.sqrt(np.mean((y - y.mean()) ** 2)))
    return out


def _pct(values: Sequence[float], q: float) -> float | None:
    arr = np.asarray(values, dtype=float)
    return float(np.percentile(arr, q)) if arr.size else None


BREAKDOWN = (
    ("grid->pmu", "pmu", "wall_hop_in_s"),
    ("pmu", "pmu", "wall_work_s"),
    ("pmu->controller", "controller", "wall_hop_in_s"),
    ("controller", "controller", "wall_work_s"),
    ("controller->grid", "grid_sim", "wall_hop_in_s"),
)
"""The wall-clock critical path in order: ``(part, node, result key)`` (see ``HopTimes``)."""


def latency_breakdown(results: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """p50 and p99 (s) of each DDS hop and each node's work on the critical path.

    Realtime runs only (lockstep runs record none). A node's work is timed only when its input
    link has no emulated delay; parts with fewer than 10 samples are left out.
    """
    out = {}
    for part, node, key in BREAKDOWN:
        x = results.get(node, {}).get(key) or []
        if len(x) >= 10:
            out[part] = {"p50_s": _pct(x, 50), "p99_s": _pct(x, 99), "n": len(x)}
    return out


def summarize(
    results: dict[str, dict[str, Any]], scenario: Any, signal: str = "16_17"
) -> dict[str, Any]:
    """Combine the node results of one run.

    Parameters
    ----------
    results : dict
        ``{"grid_sim": ..., "pmu": ..., "controller": ...}`` as written by the nodes (missing
        nodes allowed).
    scenario : Scenario
        The scenario that ran.
    signal : str
        Monitored line whose active power is analysed.

    Returns
    -------
    dict
        Oscillation metrics, saturation time, frame counts and latency percentiles.
    """
    g = results.get("grid_sim", {})
    out: dict[str, Any] = {"scenario": scenario.name, "clock": g.get("clock", scenario.clock)}
    t = np.asarray(g.get("t", []), dtype=float)
    if t.size:
        mon = g["monitor"]
        name = signal if signal in mon else mon[0]
        y = np.asarray(g["p"], dtype=float)[:, mon.index(name)]
        t_clear = max((max(e.times()) for e in scenario.events), default=0.0)
        out["signal"] = f"P_{name}"
        out["oscillation"] = oscillation_metrics(t, y, t_clear + 0.5)
        mod = np.abs(np.asarray(g["modulation"], dtype=float))
        sat = (mod >= g["limit"] * (1 - 1e-6)) & (g["limit"] > 0)
        out["saturation_time_s"] = float(sat.any(axis=1).sum() * scenario.period_s)
        out["max_modulation"] = float(mod.max()) if mod.size else 0.0
        out["simulated_s"] = float(t[-1])
        out["wall_s"] = g.get("wall_s")
        if g.get("wall_s"):
            out["realtime_ratio"] = float(t[-1] / g["wall_s"])
    out["commands"] = {
        "received": g.get("commands_received", 0),
        "applied": g.get("commands_applied", 0),
        "rejected": g.get("commands_rejected", {}),
        "link_lost": g.get("link", {}).get("dropped", 0),
        "deadline_misses": g.get("deadline_misses", 0),
    }
    out["watchdog_trips_s"] = g.get("watchdog_trips", [])
    pm = results.get("pmu", {})
    pdc = pm.get("pdc", {})
    ct = results.get("controller", {})
    out["frames"] = {
        "pmu_frames": pm.get("frames_out", 0),
        "lost_pmu_to_pdc": pm.get("link", {}).get("dropped", 0),
        "late_at_pdc": pdc.get("late", 0),
        "sets_complete": pdc.get("sets_complete", 0),
        "sets_incomplete": pdc.get("sets_incomplete", 0),
        "lost_pdc_to_controller": ct.get("link", {}).get("dropped", 0),
    }
    lat = ct.get("latency_sim", {})
    wall = g.get("wall_latency_s", [])
    out["latency"] = {
        "sim_p50_s": lat.get("p50_s"),
        "sim_p99_s": lat.get("p99_s"),
        "wall_p50_s": _pct(wall, 50),
        "wall_p99_s": _pct(wall, 99),
        "controller_compute_p99_s": ct.get("compute_p99_s"),
        "breakdown": latency_breakdown(results),
    }
    if ct:
        out["controller"] = {
            "name": ct.get("controller"),
            "steps": ct.get("steps"),
            "missing_steps": ct.get("missing_steps"),
            "saturated_time_s": ct.get("saturated_time_s"),
            "unmeasured_inputs": ct.get("unmeasured_inputs", []),
        }
    return out


def _ms(x: float | None) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{1e3 * x:.2f} ms"


def format_summary(s: dict[str, Any]) -> str:
    """Return the summary as a few lines of text."""
    lines = [f"scenario {s['scenario']} ({s['clock']})"]
    if "simulated_s" in s:
        ratio = s.get("realtime_ratio")
        extra = f", {ratio:.1f}x real time" if ratio else ""
        lines.append(
            f"  simulated {s['simulated_s']:.2f} s in {s.get('wall_s') or 0:.2f} s wall{extra}"
        )
        o = s["oscillation"]
        if o.get("damping") is not None:
            fit = o.get("fit_error")
            warn = (
                f" (fit error {100 * fit:.0f} %: not a clean ringdown, do not trust the damping)"
                if fit is not None and fit > FIT_ERROR_LIMIT
                else ""
            )
            lines.append(
                f"  interarea oscillation ({s['signal']}): {o['freq_hz']:.3f} Hz, damping "
                f"{100 * o['damping']:.1f} %, amplitude {o['amplitude']:.4f} pu{warn}"
            )
        else:
            lines.append(f"  interarea oscillation ({s['signal']}): no mode found in 0.1-1 Hz")
        st = o.get("settling_time_s")
        lines.append(
            "  settling time (5 % band): " + ("not settled" if st is None else f"{st:.2f} s")
        )
        lines.append(
            f"  time in saturation {s['saturation_time_s']:.3f} s, max |modulation| "
            f"{s['max_modulation']:.4f} pu"
        )
    c, f, lat = s["commands"], s["frames"], s["latency"]
    lines.append(
        f"  commands: received {c['received']}, applied {c['applied']}, rejected "
        f"{sum(c['rejected'].values())}, lost on link {c['link_lost']}, deadline misses "
        f"{c['deadline_misses']}; watchdog trips {len(s['watchdog_trips_s'])}"
    )
    lines.append(
        f"  frames: {f['pmu_frames']} PMU frames, lost PMU->PDC {f['lost_pmu_to_pdc']}, late at "
        f"PDC {f['late_at_pdc']}, sets complete {f['sets_complete']} / incomplete "
        f"{f['sets_incomplete']}, lost PDC->controller {f['lost_pdc_to_controller']}"
    )
    lines.append(
        f"  latency measurement->command: simulated p50 {_ms(lat['sim_p50_s'])} p99 "
        f"{_ms(lat['sim_p99_s'])}; wall p50 {_ms(lat['wall_p50_s'])} p99 {_ms(lat['wall_p99_s'])}"
    )
    parts = lat.get("breakdown") or {}
    if parts:
        lines.append(
            "  wall latency by part, p50 / p99: "
            + ", ".join(f"{k} {_ms(v['p50_s'])} / {_ms(v['p99_s'])}" for k, v in parts.items())
        )
    sched = s.get("scheduling") or {}
    if any(v != "SCHED_OTHER" for v in sched.values()):
        lines.append("  scheduling: " + ", ".join(f"{n} {v}" for n, v in sched.items()))
    um = s.get("controller", {}).get("unmeasured_inputs")
    if um:
        lines.append(f"  WARNING: controller inputs not measured by any PMU: {', '.join(um)}")
    return "\n".join(lines)
