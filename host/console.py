"""``nwmr``: the project's one console command (``[project.scripts]`` in pyproject.toml).

    nwmr codegen [ARGS...]   = python -m codegen [ARGS...]   (design, headers, calibration fits)
    nwmr COMMAND [ARGS...]   = python -m host COMMAND [ARGS...]   (simulate, report, replay, ...)

Both ``python -m`` forms stay as they are; this only dispatches, so flags, output and exit
status are the same (0 success, 1 ``--check`` found differences, 2 a user mistake).
"""
from __future__ import annotations

import argparse
import sys

PROG = "nwmr"


def _usage() -> str:
    from . import __main__ as host_main

    host = host_main.build_parser(prog=PROG)
    commands = sorted(next(a for a in host._actions                # the registered subcommands
                           if isinstance(a, argparse._SubParsersAction)).choices)
    return (f"usage: {PROG} COMMAND [ARGS...]\n\n"
            "The NWMR toolchain in one command: design and C headers (codegen), closed-loop "
            "simulation through the C core, replay, the serial link to the robot, calibration "
            "and processor-in-the-loop runs.\n\n"
            "commands:\n"
            f"  codegen       design + headers from the config, calibration fits "
            f"(= python -m codegen; `{PROG} codegen --help`)\n"
            f"  {', '.join(commands)}\n"
            f"                the host tools (= python -m host COMMAND; `{PROG} COMMAND --help`)\n")


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:                                  # a user mistake: usage on stderr, status 2
        sys.stderr.write(_usage())
        return 2
    if args[0] in ("-h", "--help", "help"):
        sys.stdout.write(_usage())
        return 0
    if args[0] == "--version":
        from codegen import __version__
        print(f"nwmr-fusion {__version__}")
        return 0
    if args[0] == "codegen":
        from codegen.__main__ import main as codegen_main
        return codegen_main(args[1:], prog=f"{PROG} codegen")
    from .__main__ import flushed, main as host_main
    return flushed(host_main(args, prog=PROG))


if __name__ == "__main__":
    sys.exit(main())
