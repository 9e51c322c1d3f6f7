"""Benchmark: 100 PMUs at 60 frames/s on the reliable QoS profile, counting lost frames.

Runs the graph open loop in realtime with 100 PMUs (``pmu_qos = reliable``) and records every
topic; the loss count is PMU frames published by the pmu node minus frames received by the
recorder on the 100 per-PMU topics.

Usage: ``.venv/bin/python bench/pmu_throughput.py [--seconds 10] [--pmus 100]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench._common import write_scenario  # noqa: E402
from wadc_ros._orchestrate import run_scenario  # noqa: E402
from wadc_ros._recorder import read_recording  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--pmus", type=int, default=100)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sc = Path(tmp) / "tp.toml"
        write_scenario(sc, None, args.seconds, 0.0, 0.0, "realtime", n_pmus=2)
        text = sc.read_text()
        head, _, tail = text.partition("\n[[pmus]]")
        tail = tail[tail.index("\n[pdc]") :]
        pmus = ""
        for k in range(args.pmus):
            bus = 1 + k % 39
            pmus += f"\n[[pmus]]\nid = {k + 1}\nbus = {bus}\nrate = 60\n"
        sc.write_text(head + pmus + tail)
        rec = Path(tmp) / "tp.mcap"
        res = run_scenario(sc, record=rec, domain_id=1 + os.getpid() % 200, pmu_qos="reliable")
        r = read_recording(rec)
    sent = res.results["pmu"]["frames_out"]
    got = sum(len(r.on_topic(f"/wadc/pmu/pmu{k + 1}")) for k in range(args.pmus))
    steps = len(res.results["grid_sim"]["t"])
    print(f"{args.pmus} PMUs at 60 frames/s, reliable profile, {args.seconds:.0f} s realtime")
    print(f"raw steps {steps}, PMU frames published {sent}, received by the recorder {got}")
    print(f"lost: {sent - got} ({100 * (sent - got) / max(sent, 1):.3f} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
