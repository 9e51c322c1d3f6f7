"""Subcommands ``design`` and ``robustness``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_design(args: argparse.Namespace) -> int:
    from ._pipeline import DesignError, load_design, run_design

    try:
        spec = load_design(args.design_file)
        res = run_design(spec, args.out, controller_path=args.controller, plots=not args.no_plots)
    except DesignError as exc:
        print(f"wadc design: error: {exc}", file=sys.stderr)
        return 1
    if args.robustness:
        from ._robustness import robustness_sweep

        robustness_sweep(spec, res.controller_path, Path(args.out))
    return 0


def _cmd_robustness(args: argparse.Namespace) -> int:
    from ._pipeline import DesignError, load_design
    from ._robustness import robustness_sweep

    try:
        spec = load_design(args.design_file)
        robustness_sweep(spec, args.controller, Path(args.out))
    except DesignError as exc:
        print(f"wadc robustness: error: {exc}", file=sys.stderr)
        return 1
    return 0


def register(subparsers) -> None:
    """Add the ``design`` and ``robustness`` subcommands."""
    p = subparsers.add_parser(
        "design",
        help="design a wide-area damping controller from a TOML design file",
        description="Signal selection (geometric measures), balanced reduction, mixed H2/H-inf "
        "synthesis with pole placement, verification on the full model, controller file.",
    )
    p.add_argument("design_file", help="TOML design file (see design/README.md)")
    p.add_argument("--out", required=True, help="directory for tables, JSON and PNG reports")
    p.add_argument("--controller", help="controller file to write (default: from the design file)")
    p.add_argument("--robustness", action="store_true", help="also run the robustness sweep")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_cmd_design)
    r = subparsers.add_parser(
        "robustness",
        help="closed-loop interarea damping at other operating points (line outages, transfers)",
    )
    r.add_argument("design_file", help="TOML design file (case, operating point, sweep)")
    r.add_argument("controller", help="controller JSON file")
    r.add_argument("--out", default=".", help="directory for robustness.txt / robustness.json")
    r.set_defaults(func=_cmd_robustness)
