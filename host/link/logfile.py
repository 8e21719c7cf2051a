"""Telemetry CSV logs: one row per TELEMETRY frame, every field, a header row, units.

Layout::

    # nwmr telemetry log: protocol 1 (layouts 0x6CF90245), board K64F, design 0x1A2B3C4D, ...
    # units: gx,gy,gz rad/s; ax,ay,az m/s^2; mx,my,mz uT (also *_cal); t_s = tick x imu_dt_s ...
    host_t_s,t_s,seq,tick,traj_t_s,faults,roll_rad,...,gx,gy,gz,ax,ay,az,mx,my,mz,gx_cal,...

``t_s`` is the sample time (tick x rates.imu_dt_s, increasing) and the raw IMU columns are named
as ``host replay`` and ``codegen calibrate-*`` expect them (t_s, gx..mz), so a monitor log feeds
those tools directly; the telemetry's own t_s (trajectory time, 0 until started) is
``traj_t_s``. Every other column carries its unit in its name (pose_fb_x_m, e_phi_rad,
wheel_r_rad_s). Lines starting with '#' are comments.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from codegen import protocol as spec

from ..errors import UserError
from .codec import Packet, telemetry_columns, telemetry_row

UNITS_LINE = ("# units: gx,gy,gz rad/s; ax,ay,az m/s^2; mx,my,mz uT (the *_cal columns likewise, "
              "after calibration); host_t_s s since the log started (host clock); t_s s = tick x "
              "rates.imu_dt_s (sample time); traj_t_s s trajectory time; every other unit is in "
              "the column name")
COLUMNS = ["host_t_s", "t_s"] + telemetry_columns()
INT_FIELDS = {f.name for f in spec.BY_NAME["TELEMETRY"].fields if f.type != "f32"}


def _fmt(v) -> str:
    if isinstance(v, float):
        return repr(v) if not math.isfinite(v) else f"{v:.9g}"
    return str(v)


class TelemetryLog:
    """Writes TELEMETRY packets as CSV rows; flushes every row so a crash loses nothing."""

    def __init__(self, path, hello: Packet | None = None, source: str = "", dt_s: float = 0.02):
        self.path = Path(path)
        self.dt_s = dt_s
        try:
            self.f = open(self.path, "w", newline="")
        except OSError as exc:
            raise UserError(f"cannot write log {self.path}: {exc.strerror or exc}") from None
        self.rows = 0
        self.f.write(header_comment(hello, source) + "\n")
        self.f.write(UNITS_LINE + "\n")
        self.w = csv.writer(self.f, lineterminator="\n")
        self.w.writerow(COLUMNS)

    def write(self, host_t_s: float, p: Packet) -> None:
        self.w.writerow([_fmt(round(host_t_s, 6)), _fmt(round(p["tick"] * self.dt_s, 6))] +
                        [_fmt(v) for v in telemetry_row(p)])
        self.f.flush()
        self.rows += 1

    def close(self) -> None:
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def header_comment(hello: Packet | None, source: str = "") -> str:
    s = f"# nwmr telemetry log: protocol {spec.PROTO_VERSION} (layouts 0x{spec.schema_hash_u32():08X})"
    if hello is not None:
        from .link import board_name

        s += (f", board {board_name(hello['board_id'])}, firmware design 0x{hello['design_hash']:08X}"
              f", generator {hello['generator_version'] or '?'}")
    if source:
        s += f", from {source}"
    return s


def read_csv(path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Columns of a CSV (plain or gzip; comment lines '#' skipped) as float arrays (NaN allowed).

    UserError for a missing or unreadable file, no header, missing ``required`` columns, a text
    or empty cell, or no data rows; the message names the file, the row and the column. The
    reading itself is codegen.csvlog's (bulk, any field size, UTF-8 BOM accepted)."""
    from codegen.csvlog import CsvError, read_columns, show_cell

    path = Path(path)
    try:
        _lines, data, cols = read_columns(path, list(required) if required else None,
                                          finite=(), float32=False)
    except CsvError as exc:
        k = exc.kind
        if k == "read":
            msg = f"cannot read {path}: {exc.reason}"
        elif k == "decode":
            msg = f"{path}: not a text CSV file"
        elif k == "empty":
            msg = f"{path}: no header row"
        elif k == "missing":
            h = exc.header
            msg = (f"{path}: missing column(s) {', '.join(exc.missing)} "
                   f"(has {', '.join(h[:12])}{'...' if len(h) > 12 else ''})")
        else:
            msg = f"{path}:{exc.line}: column {exc.column}: {show_cell(exc.cell or '')} is not a number"
        raise UserError(msg) from None
    if not len(data):
        raise UserError(f"{path}: no data rows")
    return {c: data[:, j].copy() for j, c in enumerate(cols)}
