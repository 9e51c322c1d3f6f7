"""Benchmark: measurement-to-command latency through the node graph in wall-clock mode.

Ten PMUs at 60 frames/s, realtime clock, no injected delay or loss on any link, PDC wait window
20 ms. The grid records the wall time at which it publishes the phasors of each reporting
instant and the wall time at which the command computed from them arrives back (grid_sim ->
pmu/PDC -> controller -> grid_sim, three DDS hops). Runs the graph ``--runs`` times with each
serializer (cyclonedds-python's and the generated codec, interleaved) and prints side by side
the median p50/p90/p99 (target p99 < 5 ms), the share of commands later than 5 ms, the CPU
per reporting period of each node, and the codec cost per message.

Usage: ``.venv/bin/python bench/graph_latency.py [--seconds 10] [--runs 3] [--codec both]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench._common import codec_costs, write_controller, write_scenario  # noqa: E402
from wadc_ros._orchestrate import run_scenario  # noqa: E402
from wadc_ros._transport import CODEC_ENV  # noqa: E402

NODES = ("grid_sim", "pmu", "controller")


def _one(sc: Path, codec: str) -> dict:
    os.environ[CODEC_ENV] = codec
    res = run_scenario(sc, domain_id=1 + os.getpid() % 200)
    g = res.results["grid_sim"]
    lat = np.asarray(g["wall_latency_s"]) * 1e3
    lat = lat[len(lat) // 10 :]  # skip the start-up transient
    steps = len(g["t"])
    return {
        "p50": float(np.percentile(lat, 50)),
        "p90": float(np.percentile(lat, 90)),
        "p99": float(np.percentile(lat, 99)),
        "max": float(lat.max()),
        "over5": float(np.mean(lat > 5.0) * 100),
        "n": len(lat),
        **{n: res.results[n].get("loop_cpu_s", np.nan) / steps * 1e6 for n in NODES},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--pmus", type=int, default=10)
    ap.add_argument("--runs", type=int, default=3, help="runs per codec (median)")
    ap.add_argument("--codec", choices=("both", "generated", "cyclonedds"), default="both")
    args = ap.parse_args()
    codecs = ("cyclonedds", "generated") if args.codec == "both" else (args.codec,)
    out: dict[str, list[dict]] = {c: [] for c in codecs}
    with tempfile.TemporaryDirectory() as tmp:
        ctrl = write_controller(Path(tmp) / "LL1.json")
        sc = write_scenario(
            Path(tmp) / "lat.toml", ctrl, args.seconds, 0.0, 0.0, "realtime", n_pmus=args.pmus
        )
        sc.write_text(sc.read_text().replace("delay_s = 0.002", "delay_s = 0.0"))
        for _ in range(args.runs):
            for c in codecs:
                out[c].append(_one(sc, c))
    print(f"{args.pmus} PMUs at 60 frames/s, realtime, {args.seconds:.0f} s, no injected delay")
    print(f"medians of {args.runs} interleaved runs; CPU = node process CPU per reporting period")
    print(
        f"{'codec':<11} {'p50 ms':>7} {'p90 ms':>7} {'p99 ms':>7} {'max ms':>7} {'>5ms %':>7}"
        + "".join(f" {n + ' us':>14}" for n in NODES)
    )
    med = {}
    for c, runs in out.items():
        m = med[c] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        print(
            f"{c:<11} {m['p50']:>7.2f} {m['p90']:>7.2f} {m['p99']:>7.2f} {m['max']:>7.1f} "
            f"{m['over5']:>7.2f}" + "".join(f" {m[n]:>14.0f}" for n in NODES)
        )
        print(f"{'':<11} p99 of each run: " + ", ".join(f"{r['p99']:.2f}" for r in runs))
    if len(codecs) == 2:
        a, b = med["cyclonedds"], med["generated"]
        print(
            f"generated / cyclonedds: p50 x{b['p50'] / a['p50']:.2f}, "
            f"p99 x{b['p99'] / a['p99']:.2f} "
            f"(target p99 < 5 ms: {'met' if b['p99'] < 5 else 'NOT met'})"
        )
    cost = codec_costs(n_pmus=args.pmus)
    cy, ge = cost["cyclonedds"], cost["generated"]
    print(
        f"PdcFrame of {args.pmus} PMUs, us per message: cyclonedds ser {cy['ser']:.0f} / de "
        f"{cy['de']:.0f}, rosbags ser {cost['rosbags']['ser']:.0f} / de "
        f"{cost['rosbags']['de']:.0f}, generated ser {ge['ser']:.0f} / de {ge['de']:.0f} "
        f"(x{cy['ser'] / ge['ser']:.1f} / x{cy['de'] / ge['de']:.1f} faster than cyclonedds)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
