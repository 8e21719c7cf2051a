"""The core's enums, fault bits and capacities for the host tools: names <-> values.

The one definition is codegen/enums.py (codegen must not import host); it is rendered into
firmware/generated/core_enums.h and the cffi cdef, so the C core, the host and every argparse
choice agree by construction (tests/test_enums_once.py)."""
from __future__ import annotations

from codegen.enums import (ACCEL_ZVU_MAX, CONTROLLERS, ESTIMATORS, FAULT_BITS, FAULTS,  # noqa: F401
                           FEEDBACKS, STATES, TRAJ_MAX_SEGMENTS)

#: feedbacks a robot can use (truth exists only in simulation)
ROBOT_FEEDBACKS = tuple(f for f in FEEDBACKS if f != "truth")

STATE = {name: i for i, name in enumerate(STATES)}          # "fault" -> 3
APP_IDLE, APP_RUNNING, APP_DONE, APP_FAULT = range(len(STATES))      # app_state_t order

_KINDS = {"controller": CONTROLLERS, "feedback": FEEDBACKS, "estimator": ESTIMATORS,
          "state": STATES}


def value(kind: str, name: str) -> int:
    """'feedback', 'agm' -> 2; ValueError naming the choices for an unknown name."""
    names = _KINDS[kind]
    try:
        return names.index(str(name).lower())
    except ValueError:
        raise ValueError(f"unknown {kind} {name!r}: choose one of {', '.join(names)}") from None


def name(kind: str, v: int) -> str:
    """'feedback', 2 -> 'agm'; an unknown value as e.g. 'feedback7'."""
    names = _KINDS[kind]
    return names[v] if 0 <= int(v) < len(names) else f"{kind}{int(v)}"


def check(kind: str, name_: str, allowed=None) -> str:
    """The one validation of a controller / feedback / estimator name (every command and the
    library use it). Returns the name; UserError (one line, exit status 2) naming the choices."""
    from ..errors import UserError

    names = tuple(allowed) if allowed is not None else _KINDS[kind]
    if name_ not in names:
        raise UserError(f"unknown {kind} {name_!r}: choose one of {', '.join(names)}")
    return name_
