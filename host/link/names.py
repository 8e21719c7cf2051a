"""Names of the core's enums and fault bits, read from the C headers (app.h, control.h) so the
host never retypes them: faults decode to APP_FAULT_* names, state/feedback/controller to text."""
from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

INCLUDE = Path(__file__).resolve().parents[2] / "firmware" / "core" / "include"

_FAULT_RE = re.compile(r"#define\s+APP_FAULT_(\w+)\s+\(\s*1u?\s*<<\s*(\d+)\s*\)")
_ENUM_RE = re.compile(r"typedef\s+enum\s*\{([^}]*)\}\s*(\w+)\s*;", re.S)


@lru_cache(maxsize=None)
def _enums() -> dict[str, dict[int, str]]:
    out: dict[str, dict[int, str]] = {}
    for header in ("app.h", "control.h"):
        text = (INCLUDE / header).read_text()
        text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        for body, name in _ENUM_RE.findall(text):
            values, nxt = {}, 0
            for item in body.split(","):
                item = item.strip()
                if not item:
                    continue
                key, _, val = item.partition("=")
                nxt = int(val.strip(), 0) if val.strip() else nxt
                values[nxt] = key.strip()
                nxt += 1
            out[name] = values
    return out


@lru_cache(maxsize=None)
def fault_bits() -> dict[int, str]:
    """bit value -> short name (NONFINITE, KF, ...)."""
    text = (INCLUDE / "app.h").read_text()
    return {1 << int(bit): name for name, bit in _FAULT_RE.findall(text)}


def fault_names(faults: int) -> list[str]:
    """Names of the set bits; unknown bits as BIT<n>."""
    names = []
    known = fault_bits()
    for bit in range(32):
        v = 1 << bit
        if faults & v:
            names.append(known.get(v, f"BIT{bit}"))
    return names


def _short(full: str, prefix: str) -> str:
    return full[len(prefix):].lower() if full.startswith(prefix) else full.lower()


def state_name(v: int) -> str:
    return _short(_enums().get("app_state_t", {}).get(v, f"state{v}"), "APP_")


def feedback_name(v: int) -> str:
    return _short(_enums().get("feedback_mode_t", {}).get(v, f"feedback{v}"), "FEEDBACK_")


def controller_name(v: int) -> str:
    return _short(_enums().get("controller_kind_t", {}).get(v, f"controller{v}"), "CONTROLLER_")


def feedback_value(name: str) -> int:
    """'odometry' -> 0 ... ; ValueError for an unknown name."""
    for v, full in _enums()["feedback_mode_t"].items():
        if _short(full, "FEEDBACK_") == name.lower():
            return v
    raise ValueError(f"unknown feedback {name!r}")


def controller_value(name: str) -> int:
    for v, full in _enums()["controller_kind_t"].items():
        if _short(full, "CONTROLLER_") == name.lower():
            return v
    raise ValueError(f"unknown controller {name!r}")
