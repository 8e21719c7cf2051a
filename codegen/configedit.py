"""Write calibration results into the [calibration] table of the config, keeping every comment,
the key order and all other sections (tomlkit round-trip).

The edited text is validated with :func:`codegen.config.parse_config` before it replaces the
file (written to a temporary file in the same directory, then os.replace), so a failed or
invalid update leaves the config untouched. Used by ``python -m codegen calibrate-* --write-config``
and by the host's ``calibrate`` command.
"""
from __future__ import annotations

import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import tomlkit

from .config import load_toml, parse_config
from .errors import ConfigError


def _num(x: Any) -> float:
    # 10 significant digits: beyond float32 precision, and readable in the config.
    return float("%.10g" % float(x))


def _vector(values: Sequence[float]) -> Any:
    arr = tomlkit.array()
    arr.extend([_num(v) for v in values])
    return arr


def _matrix(rows: Any) -> Any:
    arr = tomlkit.array()
    for row in np.asarray(rows, dtype=float):
        arr.append([_num(v) for v in row])
    return arr


def _set(table: Any, key: str, item: Any) -> None:
    """Replace ``table[key]`` keeping the old item's trailing comment."""
    old_trivia = getattr(table.get(key), "trivia", None)
    if not hasattr(item, "trivia"):
        item = tomlkit.item(item)
    if old_trivia is not None and old_trivia.comment:
        item.trivia.comment_ws = old_trivia.comment_ws      # keep "  # ..." as it was
        item.trivia.comment = old_trivia.comment
    table[key] = item


def update_calibration(path: str | Path, *, accel_offset_m_s2: Sequence[float] | None = None,
                       gyro_offset_rad_s: Sequence[float] | None = None,
                       mag_hard_iron: Sequence[float] | None = None,
                       mag_soft_iron_inv: Any = None,
                       mag_heading_offset_rad: float | None = None) -> list[str]:
    """Set the given [calibration] keys of the config at ``path``; others are left alone.

    Parameters
    ----------
    path : path of the config (codegen/robot.toml)
    accel_offset_m_s2, gyro_offset_rad_s, mag_hard_iron : 3 floats, optional
    mag_soft_iron_inv : 3x3, optional
        W^-1 (what the firmware applies, (4.30)); must be symmetric positive definite.
    mag_heading_offset_rad : float, optional

    Returns
    -------
    list of str
        the dotted keys written.

    Raises
    ------
    ConfigError
        unreadable config, no [calibration] table, or a result that does not validate (the file
        is then not modified).
    """
    p = Path(path)
    _, raw = load_toml(p)                   # readable and valid TOML, else ConfigError
    doc = tomlkit.parse(raw.decode("utf-8"))
    if "calibration" not in doc:
        raise ConfigError("calibration", f"{p} has no [calibration] table to update")
    table = doc["calibration"]
    written = []
    updates = (("accel_offset_m_s2", accel_offset_m_s2, _vector),
               ("gyro_offset_rad_s", gyro_offset_rad_s, _vector),
               ("mag_hard_iron", mag_hard_iron, _vector),
               ("mag_soft_iron_inv", mag_soft_iron_inv, _matrix))
    for key, value, make in updates:
        if value is not None:
            _set(table, key, make(value))
            written.append(f"calibration.{key}")
    if mag_heading_offset_rad is not None:
        _set(table, "mag_heading_offset_rad", _num(mag_heading_offset_rad))
        written.append("calibration.mag_heading_offset_rad")
    text = tomlkit.dumps(doc)
    parse_config(tomllib.loads(text), source_name=p.name, raw=text.encode("utf-8"))
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, p.stat().st_mode & 0o7777)    # mkstemp makes 0600; keep the file's mode
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return written
