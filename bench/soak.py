"""Soak test: the wall-clock node graph for a long time; memory and latency drift.

Runs ``scenarios/bus16_fault.toml`` (5 PMUs at 60 frames/s, controller C1, 50 ms links) with the
realtime clock for ``--minutes`` (default 30) through :func:`wadc_ros._orchestrate.run_scenario`
(three node processes on a loopback-only DDS domain). While it runs:

* the resident set size (``VmRSS`` of ``/proc/PID/status``) of every node process is sampled
  every ``--sample-s`` seconds;
* an observer participant in this process subscribes to the raw phasors and the commands and
  measures, per reporting instant, the wall time from the raw phasors leaving the grid to the
  command computed from them arriving (the command's stamp is the time tag of the measurements
  it used), so the latency can be reported per minute (p50, p99).

Prints a per-minute table and writes it as JSON (``--out``). Usage:
``.venv/bin/python bench/soak.py [--minutes 30] [--out soak.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wadc_ros import _msgs as M  # noqa: E402
from wadc_ros._node_common import GRAPH_QOS, NAMESPACE, TOPICS  # noqa: E402
from wadc_ros._orchestrate import run_scenario  # noqa: E402
from wadc_ros._transport import Participant  # noqa: E402

BASE = REPO / "scenarios" / "bus16_fault.toml"


def rss_kib(pid: int) -> int | None:
    """Resident set size of a process (KiB), or None once it has gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def write_soak_scenario(path: Path, seconds: float) -> Path:
    """The bus-16 fault scenario, realtime, ``seconds`` long (controller path made absolute)."""
    text = BASE.read_text()
    text = text.replace("t_end_s = 20.0", f"t_end_s = {seconds:.1f}")
    text = text.replace('clock = "lockstep"', 'clock = "realtime"')
    ctl = (BASE.parent / "../controllers/C1.json").resolve()
    text = text.replace('file = "../controllers/C1.json"', f'file = "{ctl}"')
    path.write_text(text)
    return path


def soak(
    minutes: float, sample_s: float = 10.0, domain_id: int | None = None, rt_priority: int = 0
) -> dict[str, Any]:
    """Run the soak and return the per-minute figures.

    Parameters
    ----------
    minutes : float
        Duration of the run (wall-clock minutes).
    sample_s : float
        RSS sampling interval (s).
    domain_id : int, optional
        DDS domain (default from the process id).
    rt_priority : int
        ``SCHED_FIFO`` priority of the three nodes (0: normal scheduling).

    Returns
    -------
    dict
        ``minutes`` (list of per-minute rows: latency p50/p99 in ms, number of commands, RSS of
        each node in MiB at the end of the minute), ``rss`` (all samples) and the run summary.
    """
    dom = domain_id if domain_id is not None else 1 + (os.getpid() * 13) % 200
    tmp = tempfile.TemporaryDirectory(prefix="wadc_soak_")
    sc = write_soak_scenario(Path(tmp.name) / "soak.toml", minutes * 60.0)
    node = Participant(dom, "soak_observer", namespace=NAMESPACE)
    sub_raw = node.create_subscription(TOPICS["raw"], M.PdcFrame, GRAPH_QOS)
    sub_cmd = node.create_subscription(TOPICS["command"], M.ExciterCommand, GRAPH_QOS)
    group = node.create_wait_group(sub_raw, sub_cmd)
    stop = threading.Event()
    raw_wall: dict[int, float] = {}
    lat: list[tuple[float, float]] = []  # (wall time since start, latency s)
    rss: list[dict[str, Any]] = []
    t0 = [time.monotonic()]

    def observe() -> None:
        while not stop.is_set():
            group.wait(0.05)
            now = time.monotonic()
            for m in sub_raw.take():
                raw_wall[M.stamp_to_ns(m.header.stamp)] = now
            for c in sub_cmd.take():
                t_pub = raw_wall.pop(M.stamp_to_ns(c.header.stamp), None)
                if t_pub is not None:
                    lat.append((now - t0[0], now - t_pub))
            if len(raw_wall) > 2000:  # instants no command was computed from (held steps)
                for k in sorted(raw_wall)[:1000]:
                    del raw_wall[k]

    def sampler(procs: dict) -> None:
        t0[0] = time.monotonic()

        def go() -> None:
            while not stop.is_set():
                row: dict[str, Any] = {"t_s": time.monotonic() - t0[0]}
                for name, p in procs.items():
                    row[name] = rss_kib(p.pid)
                rss.append(row)
                stop.wait(sample_s)

        threading.Thread(target=go, daemon=True).start()

    th = threading.Thread(target=observe, daemon=True)
    th.start()
    try:
        res = run_scenario(
            sc,
            domain_id=dom,
            on_started=sampler,
            timeout_s=minutes * 60 + 120,
            workdir=tmp.name,
            rt_priority=rt_priority,
        )
    finally:
        stop.set()
        th.join(2)
        node.close()
    rows = []
    n_min = int(np.ceil(minutes))
    for k in range(n_min):
        lo, hi = 60.0 * k, 60.0 * (k + 1)
        sel = np.array([x for t, x in lat if lo <= t < hi]) * 1e3
        mem = [r for r in rss if lo <= r["t_s"] < hi]
        last = mem[-1] if mem else {}
        rows.append(
            {
                "minute": k + 1,
                "commands": int(sel.size),
                "p50_ms": float(np.percentile(sel, 50)) if sel.size else None,
                "p99_ms": float(np.percentile(sel, 99)) if sel.size else None,
                **{
                    f"rss_{n}_mib": (last.get(n) or 0) / 1024.0
                    for n in ("grid_sim", "pmu", "controller")
                },
            }
        )
    out = {"minutes": rows, "rss": rss, "summary": res.summary, "returncodes": res.returncodes}
    tmp.cleanup()
    return out


def main() -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="duration (default 30)")
    ap.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling interval (s)")
    ap.add_argument("--domain-id", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the nodes")
    a = ap.parse_args()
    out = soak(a.minutes, a.sample_s, a.domain_id, a.rt_priority)
    print("minute  commands  p50 ms  p99 ms  RSS grid_sim / pmu / controller (MiB)")
    for r in out["minutes"]:
        p50 = "n/a" if r["p50_ms"] is None else f"{r['p50_ms']:.2f}"
        p99 = "n/a" if r["p99_ms"] is None else f"{r['p99_ms']:.2f}"
        print(
            f"{r['minute']:6d}  {r['commands']:8d}  {p50:>6}  {p99:>6}  "
            f"{r['rss_grid_sim_mib']:.1f} / {r['rss_pmu_mib']:.1f} / {r['rss_controller_mib']:.1f}"
        )
    s = out["summary"]
    print(
        f"deadline misses {s['commands']['deadline_misses']}, watchdog trips "
        f"{len(s['watchdog_trips_s'])}, commands rejected {s['commands']['rejected']}, "
        f"exit codes {out['returncodes']}"
    )
    if a.out:
        a.out.write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
