"""Errors of the design pipeline. Both name what is wrong in one line, so a CLI can print
``error: <message>`` and exit with status 2 without a traceback."""
from __future__ import annotations


def one_line(text: str) -> str:
    """``text`` with control characters (a newline in a quoted TOML key or a file name) escaped,
    so an error message is always exactly one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class CodegenError(ValueError):
    """Base class: a user mistake in the config, a data file or a flag (never a bug)."""


class ConfigError(CodegenError):
    """A config key is missing, has the wrong type or a value the design cannot use.

    ``str(err)`` is ``"<dotted.key>: <problem>"``, e.g. ``"lqr.q_diag: must have 3 entries"``.
    """

    def __init__(self, key: str, problem: str):
        self.key = key
        self.problem = problem
        super().__init__(one_line(f"{key}: {problem}" if key else problem))


class CalibrationError(CodegenError):
    """Calibration data that cannot give a trustworthy fit (too few points, NaN, text in a
    number column, missing columns, points on a plane or a line, not an ellipsoid)."""
