"""python -m host: the host-side tools (simulation, replay, serial link, calibration, PIL).

Each subcommand lives in its own module exposing ``register(subparsers)`` which adds a parser
whose ``func`` default is ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from codegen.errors import CodegenError

from .errors import UserError

# module name -> subcommand(s) it registers
COMMAND_MODULES = [
    "host.cli_simulate",    # simulate
    "host.cli_replay",      # replay
    "host.cli_monitor",     # monitor, plot
    "host.cli_calibrate",   # calibrate
    "host.cli_pil",         # pil
    "host.cli_sweep",       # sweep
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m host",
        description="Host tools for the NWMR trajectory-tracking firmware: closed-loop simulation "
        "through the C core, replay of IMU logs, the serial link to the robot (monitor, "
        "calibration) and processor-in-the-loop runs against the emulated firmware.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, CodegenError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
