"""CLI: ``wadc tune``, ``wadc delay-sweep`` and ``wadc delay-design``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _cmd_tune(args: argparse.Namespace) -> int:
    from wadc.design import read_controller
    from wadc_ros._controller import load_controller_file

    from ._tuning import tune, write_tuning_report

    src = Path(args.controller)
    doc = json.loads(src.read_text())
    res = tune(
        doc,
        args.scenarios,
        params=args.params,
        grid=args.grid,
        max_evals=args.max_evals,
        sat_weight=args.sat_weight,
        metric=args.metric,
        linear_guard=not args.no_linear_guard,
        workers=args.workers,
        t_end_s=args.t_end,
        name=args.name,
        progress=None if args.quiet else _say,
    )
    res.controller["metadata"]["tuning"]["source_file"] = str(src)
    out = Path(args.out)
    paths = write_tuning_report(res, out)
    cpath = (
        Path(args.controller_out) if args.controller_out else out / f"{res.controller['name']}.json"
    )
    cpath.parent.mkdir(parents=True, exist_ok=True)
    cpath.write_text(json.dumps(res.controller, indent=1) + "\n")
    read_controller(cpath)  # both readers accept it
    load_controller_file(cpath)
    print(paths["markdown"].read_text())
    print(f"wrote {cpath}, {paths['json']}, {paths['markdown']}")
    return 0


def _cmd_delay_sweep(args: argparse.Namespace) -> int:
    from ._comm import DEFAULT_DELAYS_S, run_delay_sweep

    ctls: dict[str, str | None] = {"open loop": None}
    for item in args.controllers:
        name, _, f = item.rpartition("=")
        ctls[name or Path(f).stem] = f
    delays = [1e-3 * d for d in args.delays_ms] if args.delays_ms else list(DEFAULT_DELAYS_S)
    doc = run_delay_sweep(
        args.scenario,
        ctls,
        args.out,
        delays_s=delays,
        with_cases=not args.no_cases,
        nominal_s=1e-3 * args.nominal_ms,
        t_end_s=args.t_end,
        workers=args.workers,
        pade_order=args.pade_order,
        progress=None if args.quiet else _say,
    )
    print((Path(args.out) / "delay_sweep.md").read_text())
    print(f"wrote {args.out}/delay_sweep.json, .md, .png ({len(doc['delays_s'])} delays)")
    return 0


def _cmd_delay_design(args: argparse.Namespace) -> int:
    from wadc.design._delay_design import load_delay_design, run_delay_design

    spec, dly = load_delay_design(args.design)
    if args.delay_ms is not None:
        from dataclasses import replace

        dly = replace(dly, delay_s=1e-3 * args.delay_ms)
    res = run_delay_design(
        spec, dly, args.out, controller_path=args.controller_out, quiet=args.quiet
    )
    print(f"wrote {res.controller_path} (design delay {1e3 * dly.delay_s:.0f} ms, {dly.on})")
    return 0


def register(subparsers) -> None:
    """Add ``tune``, ``delay-sweep`` and ``delay-design`` to the ``wadc`` command line."""
    p = subparsers.add_parser(
        "tune",
        help="tune a controller's gain and time scale by nonlinear simulation",
        description="Adjust gain k (C, D -> kC, kD), time scale a (K(s) -> K(s/a)) and "
        "optionally an input washout of a controller to maximise the worst damping over a "
        "scenario set (lockstep runs of the node-graph cores), then write the tuned file.",
    )
    p.add_argument("controller", help="controller JSON (continuous time)")
    p.add_argument("--scenarios", nargs="+", required=True, help="scenario TOML files")
    p.add_argument("--out", required=True, help="report directory (tuning.json, tuning.md)")
    p.add_argument("--controller-out", default="", help="tuned file (default OUT/<name>.json)")
    p.add_argument("--name", default=None, help="tuned controller name (default <name>_tuned)")
    p.add_argument(
        "--params", nargs="+", default=["k", "a"], choices=["k", "a", "washout_hz"],
        help="parameters to tune (default k a)",
    )  # fmt: skip
    p.add_argument("--grid", type=int, default=3, help="grid points per parameter (default 3)")
    p.add_argument("--max-evals", type=int, default=24, help="Nelder-Mead evaluations (24)")
    p.add_argument("--sat-weight", type=float, default=0.0, help="saturation penalty weight")
    p.add_argument(
        "--metric", default="min", choices=["min", "dominant", "worst_mode"],
        help="damping per run: dominant mode on P_16_17, least-damped mode on any line, or the "
        "smaller (default)",
    )  # fmt: skip
    p.add_argument(
        "--no-linear-guard", action="store_true",
        help="do not penalise loops unstable on the full linear model with the loop delay",
    )  # fmt: skip
    p.add_argument("--t-end", type=float, default=None, help="override run length (s)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_tune)

    d = subparsers.add_parser(
        "delay-sweep",
        help="interarea damping against loop delay, jitter and loss (nonlinear and linear)",
        description="Sweep the total loop delay (split evenly over pdc->controller and "
        "controller->exciter), run jitter/loss cases, compare with the linear prediction and "
        "report the delay margins of each controller.",
    )
    d.add_argument("scenario", help="scenario TOML (e.g. scenarios/bus16_fault.toml)")
    d.add_argument(
        "--controllers", nargs="+", required=True,
        help="controller files, optionally NAME=FILE (open loop is always included)",
    )  # fmt: skip
    d.add_argument("--out", required=True, help="output directory")
    d.add_argument("--delays-ms", type=float, nargs="+", default=None, help="total delays (ms)")
    d.add_argument("--nominal-ms", type=float, default=100.0, help="delay of jitter/loss cases")
    d.add_argument("--no-cases", action="store_true", help="skip the jitter/loss cases")
    d.add_argument("--t-end", type=float, default=None, help="override run length (s)")
    d.add_argument("--pade-order", type=int, default=4, help="Pade order, linear prediction")
    d.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_cmd_delay_sweep)

    g = subparsers.add_parser(
        "delay-design",
        help="design a controller with the communication delay in the design plant",
        description="Run the design pipeline of a design file whose [delay] table (delay_s, "
        "order, on) puts a Pade delay into the design plant.",
    )
    g.add_argument("design", help="design TOML with a [delay] table")
    g.add_argument("--out", required=True, help="report directory")
    g.add_argument("--controller-out", default=None, help="controller file (default: design's)")
    g.add_argument("--delay-ms", type=float, default=None, help="override [delay] delay_s (ms)")
    g.add_argument("--quiet", action="store_true")
    g.set_defaults(func=_cmd_delay_design)
