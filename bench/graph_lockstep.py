"""Benchmark: 20 s of simulated time in lockstep through the three node processes.

Runs ``scenarios/bus16_fault.toml`` (bus-16 fault, 5 PMUs at 60 frames/s, 50 ms on the
controller links) with ``controllers/C1.json`` if it exists, else a hand-made lead-lag
controller, alternately without and with ``--record`` (every topic to MCAP), ``--runs`` times
each, and prints side by side the median real-time ratio (simulated time / wall time of the
grid's lockstep loop; target >= 10x for both) and the CPU each node spends per reporting period.

Usage: ``.venv/bin/python bench/graph_lockstep.py [--runs 3] [--codec both|generated]
[--no-controller]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench._common import write_controller  # noqa: E402
from wadc_ros._orchestrate import run_scenario  # noqa: E402
from wadc_ros._transport import CODEC_ENV  # noqa: E402

NODES = ("grid_sim", "pmu", "controller")


def _one(args: argparse.Namespace, cfile: str, record: Path | None, codec: str) -> dict:
    os.environ[CODEC_ENV] = codec
    t0 = time.monotonic()
    res = run_scenario(
        args.scenario,
        record=record,
        domain_id=1 + os.getpid() % 200,
        controller_file=cfile,
        clock="lockstep",
    )
    steps = len(res.results["grid_sim"]["t"])
    return {
        "ratio": res.summary["realtime_ratio"],
        "total_s": time.monotonic() - t0,
        "size": record.stat().st_size if record else 0,
        **{
            n: res.results[n].get("loop_cpu_s", float("nan")) / steps * 1e6
            for n in NODES
            if n in res.results
        },
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per configuration (median)")
    ap.add_argument("--codec", choices=("both", "generated", "cyclonedds"), default="generated")
    ap.add_argument("--no-controller", action="store_true")
    ap.add_argument("--scenario", default=str(REPO / "scenarios" / "bus16_fault.toml"))
    args = ap.parse_args()
    codecs = ("cyclonedds", "generated") if args.codec == "both" else (args.codec,)
    configs = [(c, rec) for c in codecs for rec in (False, True)]
    out: dict[tuple[str, bool], list[dict]] = {k: [] for k in configs}
    with tempfile.TemporaryDirectory() as tmp:
        ctrl = REPO / "controllers" / "C1.json"
        if args.no_controller:
            cfile = "none"
        elif ctrl.exists():
            cfile = str(ctrl)
        else:
            cfile = str(write_controller(Path(tmp) / "LL1.json"))
        for _ in range(args.runs):  # interleaved, so that a load change hits every config
            for codec, rec in configs:
                path = Path(tmp) / "run.mcap" if rec else None
                out[(codec, rec)].append(_one(args, cfile, path, codec))
    print(f"{Path(args.scenario).name}, controller {Path(cfile).name}, lockstep, 20 s simulated")
    print(f"medians of {args.runs} interleaved runs; CPU = node process CPU per reporting period")
    head = f"{'codec':<11} {'record':<7} {'ratio':>7} {'total s':>8}"
    head += "".join(f" {n + ' us':>14}" for n in NODES)
    print(head)
    med = {}
    for (codec, rec), runs in out.items():
        m = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        med[(codec, rec)] = m
        row = f"{codec:<11} {'yes' if rec else 'no':<7} {m['ratio']:>6.1f}x {m['total_s']:>8.2f}"
        row += "".join(f" {m.get(n, float('nan')):>14.0f}" for n in NODES)
        print(row)
    for codec in codecs:
        a, b = med[(codec, False)], med[(codec, True)]
        print(
            f"{codec}: with recording {b['ratio']:.1f}x vs without {a['ratio']:.1f}x "
            f"(ratio {b['ratio'] / a['ratio']:.2f}; target >= 10x both; file "
            f"{b['size'] / 1e6:.1f} MB)"
        )
    if len(codecs) == 2:
        for rec in (False, True):
            a, b = med[("cyclonedds", rec)], med[("generated", rec)]
            print(
                f"generated / cyclonedds codec, record={'yes' if rec else 'no'}: "
                f"real-time ratio x{b['ratio'] / a['ratio']:.2f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
