"""``wadc demo``: the README's main job on the embedded 39-bus case.

Today it runs the small-signal study (power flow, modes, coherent groups, plots) and a nonlinear
bus-16 fault; the design and the node graph join it as they land.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def _cmd_demo(args: argparse.Namespace) -> int:
    from wadc.grid import BusFault, DynamicModel, linearize, load_case, modal_analysis, simulate
    from wadc.grid._cli import plot_modes

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    case = load_case("ieee39")
    model = DynamicModel(case)
    print(f"{case.title}")
    print(
        f"power flow: {model.pf.iterations} iterations, generation {model.pf.pg.sum():.2f} MW, "
        f"load {case.network.pd.sum():.2f} MW"
    )
    lin = linearize(model)
    ma = modal_analysis(lin.A, model, [list(g) for g in lin.groups])
    print(f"\nsmall-signal model: {lin.A.shape[0]} states")
    print(ma.table())
    (out / "modes.json").write_text(json.dumps(ma.to_dict(), indent=1))
    plot_modes(ma, out / "plots")
    t0 = time.perf_counter()
    res = simulate(model, 20.0, [BusFault(16, 1.0, 1.0 + 4 / 60)])
    wall = time.perf_counter() - t0
    np.savez(out / "bus16_fault.npz", t=res.t, **res.channels)
    p = res["P_16_17"] * case.network.base_mva
    print(
        f"\nbus-16 fault, 4 cycles: 20 s simulated in {wall:.1f} s ({20 / wall:.0f}x real time); "
        f"line 16-17 swings {p[res.t > 1.1].min():.0f} .. {p[res.t > 1.1].max():.0f} MW "
        f"around {p[0]:.0f} MW"
    )
    print(f"\nwrote {out}/modes.json, {out}/plots/*.png, {out}/bus16_fault.npz")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: the 39-bus study end to end")
    p.add_argument("--out", default="out/demo", help="output folder")
    p.set_defaults(func=_cmd_demo)
