"""Benchmark: measurement-to-command latency through the node graph in wall-clock mode.

Ten PMUs at 60 frames/s, realtime clock, no injected delay or loss on any link, PDC wait window
20 ms. The grid records the wall time at which it publishes the phasors of each reporting
instant and the wall time at which the command computed from them arrives back (grid_sim ->
pmu/PDC -> controller -> grid_sim, three DDS hops). Prints p50/p99 (target p99 < 5 ms).

Usage: ``.venv/bin/python bench/graph_latency.py [--seconds 10]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.ros.test_nodes_core import write_controller, write_scenario  # noqa: E402
from wadc_ros._orchestrate import run_scenario  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--pmus", type=int, default=10)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ctrl = write_controller(Path(tmp) / "LL1.json")
        sc = write_scenario(
            Path(tmp) / "lat.toml", ctrl, args.seconds, 0.0, 0.0, "realtime", n_pmus=args.pmus
        )
        text = sc.read_text().replace("delay_s = 0.002", "delay_s = 0.0")
        sc.write_text(text)
        res = run_scenario(sc, domain_id=1 + os.getpid() % 200)
    g, c = res.results["grid_sim"], res.results.get("controller", {})
    lat = np.asarray(g["wall_latency_s"])
    lat = lat[len(lat) // 10 :]  # skip the start-up transient
    print(f"{args.pmus} PMUs at 60 frames/s, realtime, {args.seconds:.0f} s, no injected delay")
    print(f"commands: {len(lat)} measured of {g['commands_applied']} applied")
    print(
        f"measurement->command latency (wall): p50 {1e3 * np.percentile(lat, 50):.2f} ms, "
        f"p90 {1e3 * np.percentile(lat, 90):.2f} ms, p99 {1e3 * np.percentile(lat, 99):.2f} ms, "
        f"max {1e3 * lat.max():.2f} ms (target p99 < 5 ms)"
    )
    print(f"controller compute p99: {1e3 * c.get('compute_p99_s', float('nan')):.3f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
