"""Subcommand ``wadc study STUDY_FILE --out DIR``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_study(args: argparse.Namespace) -> int:
    from wadc.study._report import write_report
    from wadc.study._study import load_study, run_study

    spec = load_study(args.study_file)
    if args.runner:
        from dataclasses import replace

        spec = replace(spec, runner=args.runner)
    if args.parallel:
        from dataclasses import replace

        spec = replace(spec, parallel=args.parallel)
    out = Path(args.out)
    outcomes = run_study(spec, out, progress=not args.quiet)
    failed = [o for o in outcomes if o.error]
    if spec.attacks is not None and not args.no_attacks:
        from wadc_ros._cli_attacks import run_attacks, write_tables

        files = sorted(spec.attacks.glob("*.toml"), key=lambda f: (f.stem != "baseline", f.stem))
        write_tables(run_attacks(files, out / "attacks"), out / "attacks")
    report = write_report(
        spec, outcomes, out, tables=not args.no_tables, command=" ".join(sys.argv)
    )
    print(f"wrote {report} ({len(outcomes)} runs, {len(failed)} failed)")
    for o in failed:
        print(f"run {o.scenario} / {o.controller} failed: {o.error}", file=sys.stderr)
    return 1 if failed else 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study", help="run a study (scenarios x controllers) through the node graph; report"
    )
    p.add_argument("study_file", help="study TOML file (see wadc/study/_study.py)")
    p.add_argument("--out", required=True, help="output folder (report.md, figures, runs/)")
    p.add_argument("--runner", choices=("graph", "in-process"), help="override the study's runner")
    p.add_argument("--parallel", type=int, help="runs at a time")
    p.add_argument("--no-tables", action="store_true", help="skip the linear tables (faster)")
    p.add_argument("--no-attacks", action="store_true", help="skip the attack scenarios")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_study)
