"""Benchmark: 20 s of simulated time in lockstep through the three node processes.

Runs ``scenarios/bus16_fault.toml`` (bus-16 fault, 4 PMUs at 60 frames/s, 50 ms on each
controller link) with ``controllers/C1.json`` if it exists, else a hand-made lead-lag controller,
and prints the real-time ratio (simulated time / wall time of the grid's lockstep loop; target
>= 10x) and the total wall time including process start-up.

Usage: ``.venv/bin/python bench/graph_lockstep.py [--record FILE.mcap] [--no-controller]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.ros.test_nodes_core import write_controller  # noqa: E402
from wadc_ros._orchestrate import run_scenario  # noqa: E402
from wadc_ros._summary import format_summary  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", help="also record to this MCAP file")
    ap.add_argument("--no-controller", action="store_true")
    ap.add_argument("--scenario", default=str(REPO / "scenarios" / "bus16_fault.toml"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ctrl = REPO / "controllers" / "C1.json"
        if args.no_controller:
            cfile = "none"
        elif ctrl.exists():
            cfile = str(ctrl)
        else:
            cfile = str(write_controller(Path(tmp) / "LL1.json"))
        t0 = time.monotonic()
        res = run_scenario(
            args.scenario,
            record=args.record,
            domain_id=1 + os.getpid() % 200,
            controller_file=cfile,
            clock="lockstep",
        )
        total = time.monotonic() - t0
    s = res.summary
    print(format_summary(s))
    print(f"controller: {cfile}")
    print(
        f"lockstep real-time ratio: {s['realtime_ratio']:.1f}x "
        f"({s['simulated_s']:.1f} s simulated in {s['wall_s']:.2f} s; target >= 10x)"
    )
    print(f"total wall time including process start-up: {total:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
