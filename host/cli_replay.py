"""`replay`: attitude of a recorded IMU log through the C core's fusion filters (5.19, 5.21) or a
baseline, at the log's own sample rate.

The filters are re-derived for the log's median sample time with the codegen design functions
(via host.params.load(imu_dt_s=...)) and handed to the core's tilt_fusion / yaw_fusion through
cffi, sample by sample in the order app_step uses: calibration (4.24, 4.25, 4.30), tilt KF,
tilt-compensated magnetometer yaw (4.23) minus the heading offset, yaw KF.
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from host.errors import UserError

COLUMNS = ("t_s", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz")
BASELINE_CHOICES = ("imufusion", "madgwick", "mahony")

EPILOG = """\
Input: CSV with a header holding t_s,gx,gy,gz,ax,ay,az,mx,my,mz (any order, extra columns
ignored): time in s, gyro in rad/s, accelerometer in m/s^2, magnetometer in any unit, raw
(the config's [calibration] is applied). Any sample rate, uniform or not: the filters are
designed for the median sample time. Output: CSV t_s,roll,pitch,yaw (rad) per sample, to
--out or standard output; --json prints a summary (and the estimates when there is no --out).
Errors (missing column, text or NaN in a cell, fewer than 2 rows, non-increasing time):
one line on stderr, exit status 2."""


def register(sub) -> None:
    p = sub.add_parser("replay", help="roll/pitch/yaw of a recorded IMU log (C core filters)",
                       description="Replay a recorded IMU log through the C core's tilt and yaw "
                       "Kalman filters (or a baseline AHRS) and write the attitude per sample.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE.csv", help="IMU log (see below)")
    p.add_argument("--out", metavar="EST.csv", default=None,
                   help="write t_s,roll,pitch,yaw here (default: standard output)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--baseline", metavar="NAME", default=None,
                   help="run imufusion | madgwick | mahony instead of the thesis filters")
    p.add_argument("--config", metavar="FILE", default=None,
                   help="config file (default: codegen/robot.toml)")
    p.set_defaults(func=run)


def read_log(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,), imu (n, 9)) from the CSV, or UserError naming the problem and the line."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise UserError(f"{p}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise UserError(f"{p}: not a text file") from None
    # (line number, cells); blank lines and '#' comment lines (monitor logs start with two:
    # protocol and design hash, units) are skipped but keep the line numbers of the rest.
    numbered = [(li, r) for li, r in enumerate(csv.reader(io.StringIO(text)), start=1)
                if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not numbered:
        raise UserError(f"{p}: empty file (expected a header {','.join(COLUMNS)})")
    lines = [li for li, _ in numbered]
    rows = [r for _, r in numbered]
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise UserError(f"{p}: missing column(s) {', '.join(missing)} (header needs "
                        f"{','.join(COLUMNS)})")
    idx = [header.index(c) for c in COLUMNS]
    data = np.zeros((len(rows) - 1, len(COLUMNS)))
    for row_i, (li, r) in enumerate(zip(lines[1:], rows[1:])):
        for j, (col, k) in enumerate(zip(COLUMNS, idx)):
            if k >= len(r):
                raise UserError(f"{p}: line {li}: missing value for column {col}")
            cell = r[k].strip()
            try:
                v = float(cell)
            except ValueError:
                raise UserError(f"{p}: line {li}: column {col} is not a number: {cell!r}") from None
            if not math.isfinite(v):
                raise UserError(f"{p}: line {li}: column {col} is not finite: {cell!r}")
            data[row_i, j] = v
    if len(data) < 2:
        raise UserError(f"{p}: needs at least 2 samples, got {len(data)}")
    t = data[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if len(bad):
        raise UserError(f"{p}: line {lines[bad[0] + 2]}: time does not increase "
                        f"({t[bad[0]]:g} s then {t[bad[0] + 1]:g} s)")
    return t, data[:, 1:]


def core_attitude(params, imu: np.ndarray) -> np.ndarray:
    """(n, 3) roll, pitch, yaw from the C core's own fusion pipeline (app_step: calibration,
    tilt KF, tilt-compensated magnetometer yaw, yaw KF) with the ParamSet's models.

    The log has no start pose: the yaw filter starts on the first sample's tilt-compensated
    magnetometer heading."""
    from host.coreapp import CoreApp
    from host.reference.fusion import accel_roll_pitch, calibrate, mag_yaw, wrap_pi

    g, a, m = calibrate(params, imu[0, 0:3], imu[0, 3:6], imu[0, 6:9])
    roll0, pitch0 = accel_roll_pitch(a)
    yaw0 = float(wrap_pi(mag_yaw(m, roll0, pitch0) - params.mag_heading_offset_rad))
    app = CoreApp(params, pose0=[0.0, 0.0, yaw0])
    out = app.run(imu, np.zeros((len(imu), 2), np.int32))
    if np.any(out["faults"]):
        raise UserError("the C core faulted on this log (non-finite sample or estimate)")
    return np.column_stack([out["roll_rad"], out["pitch_rad"], out["yaw_rad"]]).astype(float)


def run(args) -> int:
    from host import baselines as BL
    from host import params as P

    if args.baseline is not None and args.baseline not in BASELINE_CHOICES:
        raise UserError(f"unknown baseline {args.baseline!r}: choose one of "
                        f"{', '.join(BASELINE_CHOICES)}")
    t, imu = read_log(args.file)
    dts = np.diff(t)
    dt = float(np.median(dts))
    if dt > 1.0:
        raise UserError(f"{args.file}: median sample time {dt:g} s is longer than 1 s: is t_s in "
                        "seconds?")
    ps = P.load(args.config, imu_dt_s=dt)
    if args.baseline is None:
        att = core_attitude(ps, imu)
        name = "thesis KF (C core)"
    else:
        cal = BL.calibrate(ps, imu)
        r, p, y = BL.attitude(args.baseline, cal, dt)
        # the heading offset applies to the baselines too (magnetic north vs nav X)
        att = np.stack([r, p, BL.wrap(y - ps.mag_heading_offset_rad)], 1)
        name = args.baseline
    text = "t_s,roll,pitch,yaw\n" + "".join(
        f"{ti:.6f},{a:.7g},{b:.7g},{c:.7g}\n" for ti, (a, b, c) in zip(t, att))
    if args.out is not None:
        try:
            Path(args.out).write_text(text)
        except OSError as exc:
            raise UserError(f"--out {args.out}: cannot write ({exc.strerror or exc})") from None
    if args.json:
        summary = {
            "file": str(args.file), "filter": name, "n_samples": int(len(t)),
            "dt_s": dt, "rate_hz": 1.0 / dt,
            "uniform": bool(np.max(np.abs(dts - dt)) <= 1e-6 + 1e-3 * dt),
            "max_dt_deviation_s": float(np.max(np.abs(dts - dt))),
            "out": args.out,
            "final": {"roll": float(att[-1, 0]), "pitch": float(att[-1, 1]),
                      "yaw": float(att[-1, 2])},
        }
        if args.out is None:
            summary.update({"t_s": t.tolist(), "roll": att[:, 0].tolist(),
                            "pitch": att[:, 1].tolist(), "yaw": att[:, 2].tolist()})
        print(json.dumps(summary))
    elif args.out is None:
        sys.stdout.write(text)
    else:
        print(f"{name}: {len(t)} samples at {1.0 / dt:.1f} Hz (median dt {dt:.4g} s) -> "
              f"{args.out}", file=sys.stderr)
    return 0
