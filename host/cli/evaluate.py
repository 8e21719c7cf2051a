"""`python -m host evaluate`: the argparse side; the work is host.tools.evaluate (callable
without argparse: evaluate(log_files([folder])) returns the table as a dict)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..tools import evaluate as T
from . import _common as A


def register(sub) -> None:
    p = sub.add_parser(
        "evaluate", help="score every estimator and baseline on logs with truth quaternions",
        description="Run every core estimator and every baseline AHRS over each log (a folder "
        "of *.csv / *.csv.gz, or files) that has truth columns qw,qx,qy,qz (optional movement) "
        "and print the RMS total / heading / inclination error in degrees per log and the mean "
        "(BROAD scoring). Progress goes to stderr; 12 logs of 3 minutes take a minute or two.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Methods: the core's estimators (" + ", ".join(T.estimator_names()) + ") and the "
        "baselines vqf (defaults), imufusion (defaults), madgwick (gain 0.12), mahony "
        "(defaults). Exit status 2 (one line) when a path is missing or no log has truth.")
    p.add_argument("paths", nargs="+", metavar="DIR_OR_FILE", help="folder(s) or log file(s)")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.add_argument("--out", metavar="FILE.json", default=None,
                   help="also write the JSON here (read by `python -m host report`)")
    p.add_argument("--methods", metavar="A,B", default=None,
                   help="comma-separated subset of the methods (default: all)")
    A.add_config_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    methods = None if args.methods is None else [m.strip() for m in args.methods.split(",")
                                                 if m.strip()]
    res = T.evaluate(T.log_files(args.paths), methods, args.config)
    if args.out is not None:
        from ..outfile import AtomicFile

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with AtomicFile(args.out, "--out") as f:
            f.write(json.dumps(res, indent=1) + "\n")
    if args.json:
        print(json.dumps(res))
    else:
        print("\n".join(T.table_lines(res)))
    return 0
