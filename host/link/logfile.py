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
import errno
import math
import os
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
    """Writes TELEMETRY packets as CSV rows, whole rows only.

    Every row goes to the file in one unbuffered write (so a crash loses nothing); when a write
    fails (a full disk: ENOSPC, /dev/full) the file is cut back to the last whole row and one
    UserError says so: the caller (monitor) stops the robot first, then reports it. ``stream``
    replaces the file (tests: an object whose write raises OSError)."""

    def __init__(self, path, hello: Packet | None = None, source: str = "", dt_s: float = 0.02,
                 stream=None):
        self.path = Path(path)
        self.dt_s = dt_s
        self.rows = 0
        self.flagged = 0
        self.bytes_ok = 0
        self.failed: str | None = None
        if stream is None:
            try:
                stream = open(self.path, "wb", buffering=0)
            except OSError as exc:
                raise UserError(f"cannot write log {self.path}: {exc.strerror or exc}") from None
        self.f = stream
        try:
            self._write(header_comment(hello, source) + "\n" + UNITS_LINE + "\n" +
                        ",".join(COLUMNS) + "\n")
        except UserError:
            self._close_quietly()
            raise

    def _write(self, text: str) -> None:
        if self.failed is not None:
            raise UserError(self.failed)
        data = memoryview(text.encode())
        try:
            while data:
                n = self.f.write(data)
                if not n:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                data = data[n:]
            flush = getattr(self.f, "flush", None)
            if flush is not None:
                flush()
        except OSError as exc:
            self._cut()
            self.failed = (f"cannot write log {self.path}: {exc.strerror or exc} (after "
                           f"{self.rows} rows; the file ends at the last whole row)")
            raise UserError(self.failed) from None
        self.bytes_ok += len(text.encode())

    def _cut(self) -> None:
        """Back to the last whole row (a device like /dev/full cannot be truncated: ignored)."""
        try:
            self.f.truncate(self.bytes_ok)
        except (OSError, ValueError, AttributeError):
            pass

    def row_text(self, host_t_s: float, p: Packet) -> str:
        return ",".join([_fmt(round(host_t_s, 6)), _fmt(round(p["tick"] * self.dt_s, 6))] +
                        [_fmt(v) for v in telemetry_row(p)]) + "\n"

    def write(self, host_t_s: float, p: Packet) -> None:
        self._write(self.row_text(host_t_s, p))
        self.rows += 1

    def write_flagged(self, host_t_s: float, p: Packet, reason: str) -> None:
        """A frame with a valid checksum but impossible content: kept, as a comment line (which
        every reader skips) naming the reason, so no tool takes it for data."""
        self._write(f"# impossible frame ({reason}): " + self.row_text(host_t_s, p))
        self.flagged += 1

    def _close_quietly(self) -> None:
        try:
            self.f.close()
        except OSError:
            pass

    def close(self) -> None:
        """Closes the file; UserError (one line) when the last data cannot be written."""
        try:
            self.f.close()
        except OSError as exc:
            raise UserError(f"cannot write log {self.path}: {exc.strerror or exc}") from None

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
