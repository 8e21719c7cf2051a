"""Sensor calibration fits of section 4.3: accelerometer and gyroscope offsets (4.24, 4.25) from a
still recording, and magnetometer hard/soft iron (4.26)-(4.40).

Magnetometer model (4.26): B_m = W R b + V, with b the earth field (|b| = B), V the hard-iron
offset and W the soft-iron matrix (symmetric). The calibrated field is B_c = W^-1 (B_m - V) (4.30)
and lies on the sphere |B_c| = B (4.29). Three fits:

* ``minmax`` (4.38)-(4.40): V = (max + min) / 2 per axis, W = I, B = mean |B_m - V|. Works on
  any data, even a flat circle from a spin in place, but is biased by uneven coverage.
* ``sphere`` (4.31)-(4.37): linear least squares on |B_m|^2 = [B_m, 1] . [2V, B^2 - |V|^2];
  W = I. Needs >= 10 points spread over a sphere.
* ``ellipsoid`` (4.26)-(4.30): least squares on the 9-parameter quadric
  x^T M x + 2 b^T x = 1 (in centred, scaled coordinates), then V = -M^-1 b and
  W^-1 = B (M / k)^(1/2) (symmetric square root), k = 1 + V^T M V, so that
  |W^-1 (B_m - V)| = B. The quadric fixes W only up to scale; the scale is chosen with
  det(W) = 1 (W redistributes the field, it does not amplify it), so B is the geometric-mean
  radius of the ellipsoid. Needs >= 20 points.

Each fit refuses data it cannot trust (too few points, NaN/inf, points on or near a plane or a
line, a quadric that is not an ellipsoid, a centre or radius whose least-squares uncertainty
exceeds 2 % of the field strength, calibrated directions covering only a cap of the sphere)
with a CalibrationError, never a silent wrong fit. The sphere and ellipsoid fits report that uncertainty (hard_iron_std,
field_strength_std).

A fit that succeeded is then checked for plausibility before anything prints or writes it, one
function per kind, called by ``python -m codegen calibrate-*`` and ``python -m host calibrate``:
:func:`check_mag_fit` (finite, field strength of the Earth's field in uT, hard iron inside the
FXOS8700CQ range, a soft iron near identity), :func:`check_gyro_offset` and
:func:`check_accel_offset` (finite, offsets small against the configured full scale of the
FXAS21002C / FXOS8700CQ, |mean| = g, and a recording that was still unless forced).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import CalibrationError

# the units every printed number and plot axis of a calibration carries
MAG_UNIT = "µT"
GYRO_UNIT = "rad/s"
ACCEL_UNIT = "m/s^2"
MIN_POINTS = {"minmax": 10, "sphere": 10, "ellipsoid": 20}
MIN_STILL_SAMPLES = 10
METHODS = ("ellipsoid", "sphere", "minmax")

# Spread test: principal standard deviations (largest first) relative to the largest. A full
# rotation gives ratios near 1; a spin in place (a circle) gives a smallest ratio ~ noise/radius.
PLANE_RATIO = 0.05
# Largest acceptable condition number of the (column-scaled) least-squares design matrix.
MAX_COND = 1e8
# Largest acceptable 1-sigma uncertainty of V and B, relative to B. Points covering only a cap
# of the sphere fit their noise well but leave the centre badly determined (a 40 degree cap
# with 0.6 % noise puts V off by ~20 % of B): such fits are refused, not returned.
MAX_REL_STD = 0.02
# Coverage: length of the mean of the calibrated unit directions (0 = all around the sphere,
# 0.5 = a hemisphere, 0.88 = a 40 degree cap, 1 = one direction). Above this the algebraic fits
# are biased by the noise even when their formal uncertainty looks small.
MAX_MEAN_DIRECTION = 0.7


@dataclass(frozen=True)
class OffsetFit:
    """Offset of a still recording: calibrated = measured + offset.

    Attributes
    ----------
    offset : ndarray (3,)
    mean, std : ndarray (3,)
        per-axis mean and standard deviation of the recording (std shows how still it was).
    n : int
        number of samples.
    """
    offset: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n: int


@dataclass(frozen=True)
class MagFit:
    """Magnetometer calibration: B_c = soft_iron_inv (B_m - hard_iron), |B_c| ~ field_strength.

    Attributes
    ----------
    method : str
        "ellipsoid", "sphere" or "minmax".
    hard_iron : ndarray (3,)
        V, in the units of the data.
    soft_iron : ndarray (3, 3)
        W, symmetric positive definite (identity for sphere and minmax).
    soft_iron_inv : ndarray (3, 3)
        W^-1, what the firmware applies (4.30).
    field_strength : float
        B, in the units of the data.
    residual_rms : float
        RMS of |B_c| - B over the points, in the units of the data.
    n : int
        number of points.
    hard_iron_std : ndarray (3,) or None
        1-sigma uncertainty of V from the least-squares covariance (None for minmax).
    field_strength_std : float or None
        1-sigma uncertainty of B (None for minmax).
    """
    method: str
    hard_iron: np.ndarray
    soft_iron: np.ndarray
    soft_iron_inv: np.ndarray
    field_strength: float
    residual_rms: float
    n: int
    hard_iron_std: np.ndarray | None = None
    field_strength_std: float | None = None

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Calibrated points (4.30): rows of soft_iron_inv (B_m - hard_iron)."""
        return (np.asarray(points, dtype=float) - self.hard_iron) @ self.soft_iron_inv.T


def _quiet(fit):
    """Run a fit without numpy floating-point warnings: data near the float64 limits overflow
    inside the least squares, and what comes out is refused as a CalibrationError (or by the
    check_* functions) in one line instead of a RuntimeWarning on stderr."""
    @functools.wraps(fit)
    def wrapper(*args, **kwargs):
        with np.errstate(all="ignore"):
            return fit(*args, **kwargs)
    return wrapper


# --------------------------------------------------------------------------------------------
# input
# --------------------------------------------------------------------------------------------

def read_csv_columns(path: str | Path, columns: Sequence[str]) -> np.ndarray:
    """Read the named columns of a CSV file with a header row into an (n, len(columns)) array.

    Plain or gzip-compressed, UTF-8 with or without BOM; extra columns are allowed; header
    names are matched case-insensitively after stripping blanks; blank lines and lines
    starting with '#' are skipped. The reading is codegen.csvlog's (bulk, any field size).

    Raises
    ------
    CalibrationError
        unreadable file, no header, a missing column, a cell that is not a number, a short row,
        a non-finite value or one beyond float32 range (the firmware's sensor type).
    """
    from .csvlog import CsvError, read_columns, show_cell

    p = Path(path)
    try:
        _lines, data, _cols = read_columns(p, columns, fold_case=True)
    except CsvError as exc:
        k, li, col = exc.kind, exc.line, exc.column
        cell = show_cell(exc.cell or "")
        if k == "read":
            msg = f"{p}: cannot read: {exc.reason}"
        elif k == "decode":
            msg = f"{p}: cannot read: not UTF-8 text"
        elif k == "empty":
            msg = f"{p}: empty file (expected a header row with {','.join(columns)})"
        elif k == "missing":
            msg = (f"{p}: missing column {exc.missing[0]!r} (header has "
                   f"{', '.join(exc.header) or 'nothing'})")
        elif k == "short":
            msg = f"{p}:{li}: column {col!r} is missing in this row"
        elif k == "text":
            msg = f"{p}:{li}: column {col!r}: {cell} is not a number"
        elif k == "nonfinite":
            msg = f"{p}:{li}: column {col!r}: {cell} is not a finite number"
        else:
            msg = (f"{p}:{li}: column {col!r}: {cell} is beyond the float32 range of the "
                   "sensor data (|x| <= 3.4e38)")
        raise CalibrationError(msg) from None
    return data.reshape(-1, len(columns))


def _points(points, minimum: int, what: str) -> np.ndarray:
    x = np.asarray(points, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise CalibrationError(f"{what}: expected n x 3 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise CalibrationError(f"{what}: the data contain NaN or infinite values")
    if x.shape[0] < minimum:
        raise CalibrationError(f"{what}: too few points: {x.shape[0]} < {minimum}")
    return x


def check_spread(points: np.ndarray, what: str, ratio: float = PLANE_RATIO) -> np.ndarray:
    """Principal standard deviations of the points, largest first; raise when they lie on or
    near a line or a plane (relative spread below ``ratio``), where a 3-D fit is undetermined."""
    x = points - points.mean(axis=0)
    sv = np.linalg.svd(x, compute_uv=False) / math.sqrt(max(len(x) - 1, 1))
    if sv[0] <= 0.0:
        raise CalibrationError(f"{what}: all points are identical")
    rel = sv / sv[0]
    if rel[1] < ratio:
        raise CalibrationError(f"{what}: the points lie (nearly) on a line (relative spread "
                               f"{rel[1]:.2g} < {ratio:g}); rotate the sensor through many "
                               "orientations")
    if rel[2] < ratio:
        raise CalibrationError(f"{what}: the points lie (nearly) on a plane (relative spread "
                               f"{rel[2]:.2g} < {ratio:g}), e.g. a spin in place only; rotate "
                               "the sensor through all orientations, or use --method minmax")
    return sv


def _lstsq(D: np.ndarray, y: np.ndarray, what: str) -> np.ndarray:
    scale = np.linalg.norm(D, axis=0)
    scale[scale == 0.0] = 1.0
    Ds = D / scale
    cond = np.linalg.cond(Ds)
    if not np.isfinite(cond) or cond > MAX_COND:
        raise CalibrationError(f"{what}: the least-squares problem is ill-conditioned "
                               f"(condition number {cond:.3g}); the points do not constrain the "
                               "fit (on a plane, a line or a small patch)")
    beta, *_ = np.linalg.lstsq(Ds, y, rcond=None)
    return beta / scale


def _uncertainty(D: np.ndarray, y: np.ndarray, p: np.ndarray, func, what: str) -> np.ndarray:
    """1-sigma uncertainty of func(p) = [v_x, v_y, v_z, b] (normalised units) for the linear
    least-squares estimate p of D p = y: cov(p) = s^2 (D^T D)^-1 with s^2 the residual variance,
    propagated through a central-difference Jacobian of func."""
    n, k = D.shape
    r = D @ p - y
    s2 = float(r @ r) / max(n - k, 1)
    cov = s2 * np.linalg.pinv(D.T @ D)
    f0 = func(p)
    J = np.empty((f0.size, k))
    for i in range(k):
        h = 1e-6 * (1.0 + abs(p[i]))
        dp = np.zeros(k)
        dp[i] = h
        J[:, i] = (func(p + dp) - func(p - dp)) / (2.0 * h)
    std = np.sqrt(np.maximum(np.diag(J @ cov @ J.T), 0.0))
    if not np.all(np.isfinite(std)):
        raise CalibrationError(f"{what}: the fit parameters are undetermined by the data")
    return std


def _check_uncertainty(std: np.ndarray, b_u: float, what: str) -> None:
    rel = float(np.max(std)) / b_u
    if rel > MAX_REL_STD:
        raise CalibrationError(
            f"{what}: the points do not pin down the fit: hard-iron/field uncertainty "
            f"{100.0 * rel:.2g} % of the field strength (> {100.0 * MAX_REL_STD:g} %); they cover "
            "only part of the sphere or are too noisy; rotate the sensor through more "
            "orientations or record more points")


def _check_coverage(cal_points: np.ndarray, what: str) -> float:
    """Mean resultant length of the calibrated directions; refuse a cap-only coverage."""
    d = cal_points / np.linalg.norm(cal_points, axis=1, keepdims=True)
    m = float(np.linalg.norm(d.mean(axis=0)))
    if m > MAX_MEAN_DIRECTION:
        raise CalibrationError(
            f"{what}: the points cover only a cap of the sphere (mean calibrated direction "
            f"length {m:.2f} > {MAX_MEAN_DIRECTION:g}; 0 = all around, 0.5 = a hemisphere); the "
            "centre would be biased: rotate the sensor through more orientations")
    return m


def _residual_rms(points: np.ndarray, v: np.ndarray, w_inv: np.ndarray, b: float) -> float:
    r = np.linalg.norm((points - v) @ w_inv.T, axis=1) - b
    return float(math.sqrt(np.mean(r * r)))


# --------------------------------------------------------------------------------------------
# accelerometer and gyroscope (4.24, 4.25)
# --------------------------------------------------------------------------------------------

@_quiet
def _offset(samples, expected: np.ndarray, what: str) -> OffsetFit:
    x = _points(samples, MIN_STILL_SAMPLES, what)
    mean = x.mean(axis=0)
    return OffsetFit(offset=expected - mean, mean=mean, std=x.std(axis=0, ddof=1), n=len(x))


def fit_accel_offset(samples, gravity_m_s2: float = 9.8) -> OffsetFit:
    """Accelerometer offset a_o = [0, 0, g] - mean(a_m) (4.24), from a still, level recording.

    Parameters
    ----------
    samples : array (n, 3)
        accelerometer samples in m/s^2, n >= 10.
    gravity_m_s2 : float
        g ([robot] gravity_m_s2; the thesis uses 9.8).
    """
    return _offset(samples, np.array([0.0, 0.0, float(gravity_m_s2)]), "accelerometer")


def fit_gyro_offset(samples) -> OffsetFit:
    """Gyroscope offset w_o = -mean(w_m) (4.25), from a still recording (n >= 10, rad/s)."""
    return _offset(samples, np.zeros(3), "gyroscope")


# --------------------------------------------------------------------------------------------
# magnetometer (4.26)-(4.40)
# --------------------------------------------------------------------------------------------

@_quiet
def fit_minmax(points) -> MagFit:
    """Hard iron from the per-axis extremes (4.38)-(4.40); W = I; B = mean |B_m - V|."""
    x = _points(points, MIN_POINTS["minmax"], "minmax fit")
    if np.all(np.ptp(x, axis=0) == 0.0):
        raise CalibrationError("minmax fit: all points are identical")
    v = 0.5 * (x.max(axis=0) + x.min(axis=0))
    b = float(np.mean(np.linalg.norm(x - v, axis=1)))
    eye = np.eye(3)
    return MagFit("minmax", v, eye, eye.copy(), b, _residual_rms(x, v, eye, b), len(x))


@_quiet
def fit_sphere(points) -> MagFit:
    """Least-squares sphere (4.31)-(4.37): V and B with W = I.

    Solves |B_m|^2 = [B_mx, B_my, B_mz, 1] beta for beta = [2V, B^2 - |V|^2] (4.34)-(4.37), in
    coordinates centred on the data mean and scaled by its spread (for conditioning).

    Raises
    ------
    CalibrationError
        fewer than 10 points, NaN/inf, points on a line or a plane, ill-conditioned problem,
        or V/B uncertain by more than MAX_REL_STD of B (points on a small part of the sphere).
    """
    x = _points(points, MIN_POINTS["sphere"], "sphere fit")
    check_spread(x, "sphere fit")
    mu = x.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((x - mu) ** 2, axis=1))))
    u = (x - mu) / s
    D = np.column_stack([u, np.ones(len(u))])
    y = np.sum(u * u, axis=1)
    beta = _lstsq(D, y, "sphere fit")
    vu = beta[:3] / 2.0
    b2 = beta[3] + vu @ vu
    if not b2 > 0.0:
        raise CalibrationError("sphere fit: the fitted radius^2 is not positive; the data are "
                               "not on a sphere")

    def params(q: np.ndarray) -> np.ndarray:
        c = q[:3] / 2.0
        return np.append(c, math.sqrt(max(q[3] + c @ c, 0.0)))
    std = _uncertainty(D, y, beta, params, "sphere fit")
    _check_uncertainty(std, math.sqrt(b2), "sphere fit")
    _check_coverage(u - vu, "sphere fit")
    v = mu + s * vu
    b = s * math.sqrt(b2)
    eye = np.eye(3)
    return MagFit("sphere", v, eye, eye.copy(), b, _residual_rms(x, v, eye, b), len(x),
                  hard_iron_std=s * std[:3], field_strength_std=s * float(std[3]))


def _sym_sqrt(a: np.ndarray) -> np.ndarray:
    w, q = np.linalg.eigh(0.5 * (a + a.T))
    return (q * np.sqrt(w)) @ q.T


def _quadric(p: np.ndarray) -> np.ndarray:
    return np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])


def _ellipsoid_params(p: np.ndarray) -> np.ndarray:
    """[centre, radius] of the quadric p (normalised units), radius = det(A)^(-1/6)."""
    M = _quadric(p)
    c = -np.linalg.solve(M, p[6:9])
    det = float(np.linalg.det(M / (1.0 + c @ M @ c)))
    return np.append(c, det ** (-1.0 / 6.0) if det > 0.0 else np.nan)


@_quiet
def fit_ellipsoid(points) -> MagFit:
    """General ellipsoid fit (4.26)-(4.30): hard iron V, soft iron W (symmetric PD), B.

    Least squares on the 9-parameter quadric x^T M x + 2 b^T x = 1 (x the data centred on its
    mean and scaled to unit RMS radius, so the origin is inside the ellipsoid and the constant
    term can be fixed), then V = -M^-1 b, A = M / (1 + V^T M V) and W^-1 = B A^(1/2) with
    B = det(A)^(-1/6), i.e. det(W) = 1.

    Raises
    ------
    CalibrationError
        fewer than 20 points, NaN/inf, points on a line or a plane, ill-conditioned problem,
        a fitted quadric that is not an ellipsoid, or V/B uncertain by more than MAX_REL_STD of B.
    """
    x = _points(points, MIN_POINTS["ellipsoid"], "ellipsoid fit")
    check_spread(x, "ellipsoid fit")
    mu = x.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((x - mu) ** 2, axis=1))))
    u = (x - mu) / s
    ux, uy, uz = u.T
    D = np.column_stack([ux * ux, uy * uy, uz * uz, 2 * ux * uy, 2 * ux * uz, 2 * uy * uz,
                         2 * ux, 2 * uy, 2 * uz])
    y = np.ones(len(u))
    p = _lstsq(D, y, "ellipsoid fit")
    M = _quadric(p)
    bvec = p[6:9]
    eig = np.linalg.eigvalsh(M)
    if eig[0] <= 0.0:
        raise CalibrationError(f"ellipsoid fit: the fitted quadric is not an ellipsoid "
                               f"(eigenvalues {np.array2string(eig, precision=3)}); the data "
                               "do not cover enough orientations")
    vu = -np.linalg.solve(M, bvec)
    k = 1.0 + vu @ M @ vu
    if not k > 0.0:
        raise CalibrationError("ellipsoid fit: the fitted quadric is empty (not an ellipsoid)")
    A = M / k                                   # (u - vu)^T A (u - vu) = 1
    b_u = float(np.linalg.det(A)) ** (-1.0 / 6.0)
    std = _uncertainty(D, y, p, _ellipsoid_params, "ellipsoid fit")
    _check_uncertainty(std, b_u, "ellipsoid fit")
    w_inv = b_u * _sym_sqrt(A)                  # |W^-1 (u - vu)| = b_u, det W^-1 = 1
    _check_coverage((u - vu) @ w_inv.T, "ellipsoid fit")
    # Back to data units: u = (x - mu) / s scales lengths by 1/s; W^-1 is scale-free.
    v = mu + s * vu
    b = s * b_u
    w_inv = 0.5 * (w_inv + w_inv.T)
    w = np.linalg.inv(w_inv)
    w = 0.5 * (w + w.T)
    if np.linalg.eigvalsh(w)[0] <= 0.0 or not np.all(np.isfinite(w)):
        raise CalibrationError("ellipsoid fit: the soft-iron matrix is not positive definite")
    return MagFit("ellipsoid", v, w, w_inv, b, _residual_rms(x, v, w_inv, b), len(x),
                  hard_iron_std=s * std[:3], field_strength_std=s * float(std[3]))


@_quiet
def fit_mag(points, method: str = "ellipsoid") -> MagFit:
    """Dispatch to :func:`fit_ellipsoid`, :func:`fit_sphere` or :func:`fit_minmax`."""
    fits = {"ellipsoid": fit_ellipsoid, "sphere": fit_sphere, "minmax": fit_minmax}
    if method not in fits:
        raise CalibrationError(f"unknown method {method!r} (expected {', '.join(METHODS)})")
    return fits[method](points)


#: Methods of :func:`fit_mag_auto` and both calibrate entry points (`python -m codegen
#: calibrate-mag --method`, `python -m host calibrate mag --method`); "auto" is the default of both.
MAG_METHODS = ("auto", "ellipsoid", "sphere", "minmax")


def fit_mag_auto(points, method: str = "auto", config_z: float = 0.0) -> tuple[MagFit, str]:
    """(MagFit, note). method "auto": the ellipsoid fit (4.26-4.30) when the points span 3-D;
    points in a plane (a spin in place) get min/max (4.38, 4.39) for x and y, z kept at the
    config's hard iron ``config_z`` (a flat spin does not observe it) and an identity soft iron;
    field_strength is then the horizontal field. Any other method: :func:`fit_mag`, no note."""
    if method != "auto":
        return fit_mag(points, method), ""
    pts = np.asarray(points, dtype=float)
    try:
        check_spread(_points(pts, MIN_POINTS["ellipsoid"], "magnetometer"), "magnetometer")
        return fit_mag(pts, "ellipsoid"), "the points span 3-D: ellipsoid fit (4.26-4.30)"
    except CalibrationError as exc:
        if "plane" not in str(exc):
            raise
    fit = fit_minmax(pts)
    v = np.array([fit.hard_iron[0], fit.hard_iron[1], config_z])
    r = np.linalg.norm(pts[:, :2] - v[:2], axis=1)
    b = float(np.mean(r))
    eye = np.eye(3)
    resid = float(np.sqrt(np.mean((r - b) ** 2)))
    fit = MagFit("minmax-xy", v, eye, eye.copy(), b, resid, len(pts))
    note = (f"the points lie in a plane (a spin in place): hard iron x, y by min/max "
            f"(4.38, 4.39); z is not observable from a flat spin and keeps its config value "
            f"{config_z:g}; soft iron identity; field_strength is the horizontal field")
    return fit, note


# --------------------------------------------------------------------------------------------
# plausibility of a result (before it is printed or written into the config)
# --------------------------------------------------------------------------------------------

#: A still robot: per-axis standard deviation of the recording above this means it moved
#: (FXAS21002C noise is ~0.002 rad/s, FXOS8700CQ ~0.01 m/s^2 per sample at 50 Hz).
STILL_GYRO_STD_RAD_S = 0.02
STILL_ACCEL_STD_M_S2 = 0.3
#: An offset larger than this fraction of the sensor's configured full scale is not a bias but
#: a wrong unit, a tilted or moving robot, or a broken sensor.
MAX_OFFSET_FRACTION = 0.1
#: |mean acceleration| of a still recording must be g within this fraction.
GRAVITY_TOLERANCE = 0.1
#: Plausible field strength B of a magnetometer fit, uT: the Earth's field is 22-67 uT at the
#: surface (a flat spin sees only its horizontal part, less), bent by steel indoors. Outside it
#: the samples are not in uT (raw counts are 0.1 uT) or not the Earth's field.
FIELD_RANGE_UT = (5.0, 200.0)
#: Eigenvalues of a plausible soft-iron correction W^-1 (det-normalised fits give ~0.8-1.2).
SOFT_IRON_EIG_RANGE = (1.0 / 3.0, 3.0)
#: Widest full scales of the IMU (shared hardware-notes.md 4, 5): used when a config has no
#: [board] accel_range_g / gyro_range_dps.
ACCEL_RANGES_G = (2, 4, 8)
GYRO_RANGES_DPS = (250, 500, 1000, 2000)
MAG_FULL_SCALE_UT = 1200.0


def sensor_full_scales(tables) -> tuple[float, float]:
    """(accelerometer m/s^2, gyroscope rad/s) full scale configured in [board] (accel_range_g,
    gyro_range_dps) of a parsed config; the sensors' widest setting where absent or invalid."""
    board = tables.get("board", {}) if hasattr(tables, "get") else {}
    board = board if hasattr(board, "get") else {}
    g = board.get("accel_range_g", ACCEL_RANGES_G[-1])
    dps = board.get("gyro_range_dps", GYRO_RANGES_DPS[-1])
    g = g if g in ACCEL_RANGES_G and not isinstance(g, bool) else ACCEL_RANGES_G[-1]
    dps = dps if dps in GYRO_RANGES_DPS and not isinstance(dps, bool) else GYRO_RANGES_DPS[-1]
    return g * 9.80665, dps * math.pi / 180.0


def _finite(what: str, **values) -> None:
    for name, v in values.items():
        if v is None:
            continue
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise CalibrationError(f"{what}: the fitted {name} is not finite "
                                   f"({np.array2string(a.ravel(), precision=3)}); the samples "
                                   "are out of the sensor's range or degenerate")


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in np.asarray(v, dtype=float).ravel()) + "]"


def _still(fit: OffsetFit, what: str, limit: float, unit: str, force: bool) -> list[str]:
    worst = float(np.max(fit.std))
    if worst <= limit:
        return []
    msg = (f"{what}: the sensor was not still (std up to {worst:.3g} {unit} > {limit:g} "
           f"{unit})")
    if not force:
        raise CalibrationError(f"{msg}; record again without touching the robot, or pass "
                               "--force to use it anyway")
    return [f"{msg}; used anyway (--force)"]


def _offset_size(fit: OffsetFit, what: str, full_scale: float, unit: str, sensor: str) -> None:
    limit = MAX_OFFSET_FRACTION * full_scale
    worst = float(np.max(np.abs(fit.offset)))
    if worst > limit:
        raise CalibrationError(
            f"{what}: offset {_vec(fit.offset)} {unit} is implausible: more than "
            f"{100 * MAX_OFFSET_FRACTION:g} % of the {sensor} full scale +-{full_scale:.4g} {unit} "
            f"(limit {limit:.3g} {unit}); check the unit and that the robot was still")


def check_gyro_offset(fit: OffsetFit, *, full_scale_rad_s: float = GYRO_RANGES_DPS[-1] *
                      math.pi / 180.0, force: bool = False) -> list[str]:
    """Refuse a gyroscope offset that would break or mislead the next build: non-finite, more
    than MAX_OFFSET_FRACTION of the configured FXAS21002C full scale, or from a recording that
    moved (std > STILL_GYRO_STD_RAD_S; accepted with ``force``, returning the warning line).

    Raises
    ------
    CalibrationError
        one line naming the value and the limit.
    """
    what = "gyroscope"
    _finite(what, offset=fit.offset, mean=fit.mean, std=fit.std)
    _offset_size(fit, what, full_scale_rad_s, "rad/s", "FXAS21002C")
    return _still(fit, what, STILL_GYRO_STD_RAD_S, "rad/s", force)


def check_accel_offset(fit: OffsetFit, gravity_m_s2: float, *,
                       full_scale_m_s2: float = ACCEL_RANGES_G[-1] * 9.80665,
                       force: bool = False) -> list[str]:
    """Refuse an accelerometer offset (4.24) that would break or mislead the next build:
    non-finite, |mean| not g within GRAVITY_TOLERANCE (not at rest, or not m/s^2), an offset
    beyond MAX_OFFSET_FRACTION of the configured FXOS8700CQ full scale, or a recording that moved
    (std > STILL_ACCEL_STD_M_S2; accepted with ``force``, returning the warning line)."""
    what = "accelerometer"
    _finite(what, offset=fit.offset, mean=fit.mean, std=fit.std)
    g_seen = float(np.linalg.norm(fit.mean))
    if abs(g_seen - gravity_m_s2) > GRAVITY_TOLERANCE * gravity_m_s2:
        raise CalibrationError(
            f"{what}: the mean acceleration has magnitude {g_seen:.4g} m/s^2, not g = "
            f"{gravity_m_s2:g} m/s^2 +- {100 * GRAVITY_TOLERANCE:g} %: the robot was not at rest "
            "or the samples are not in m/s^2")
    _offset_size(fit, what, full_scale_m_s2, "m/s^2", "FXOS8700CQ")
    return _still(fit, what, STILL_ACCEL_STD_M_S2, "m/s^2", force)


def check_mag_fit(fit: MagFit, *, full_scale_uT: float = MAG_FULL_SCALE_UT) -> None:
    """Refuse a magnetometer fit that would break or mislead the next build: any non-finite
    number, a field strength outside FIELD_RANGE_UT (not the Earth's field, or not uT), a hard
    iron that with the field exceeds the FXOS8700CQ range (+-1200 uT), or a soft-iron correction
    with eigenvalues outside SOFT_IRON_EIG_RANGE.

    Raises
    ------
    CalibrationError
        one line naming the value and the limit.
    """
    what = f"magnetometer {fit.method} fit"
    _finite(what, hard_iron=fit.hard_iron, soft_iron_inv=fit.soft_iron_inv,
            field_strength=fit.field_strength, residual_rms=fit.residual_rms)
    lo, hi = FIELD_RANGE_UT
    b = float(fit.field_strength)
    if not lo <= b <= hi:
        raise CalibrationError(
            f"{what}: field strength {b:.4g} uT is implausible (expected {lo:g} .. {hi:g} uT; "
            "the Earth's field is 22-67 uT): are the samples in uT?")
    worst = float(np.max(np.abs(fit.hard_iron)))
    if worst + b > full_scale_uT:
        raise CalibrationError(
            f"{what}: hard iron {_vec(fit.hard_iron)} uT plus the field {b:.4g} uT exceeds the "
            f"FXOS8700CQ range +-{full_scale_uT:g} uT: the sensor would saturate")
    eig = np.linalg.eigvalsh(0.5 * (fit.soft_iron_inv + fit.soft_iron_inv.T))
    elo, ehi = SOFT_IRON_EIG_RANGE
    if eig[0] < elo or eig[-1] > ehi:
        raise CalibrationError(
            f"{what}: soft-iron correction with eigenvalues {_vec(eig)} is implausible "
            f"(expected {elo:.3g} .. {ehi:g}): a magnet or steel next to the sensor, or a bad fit")


# --------------------------------------------------------------------------------------------
# figure (both calibrate entry points draw this one)
# --------------------------------------------------------------------------------------------

RAW_COLOR, CAL_COLOR = "tab:red", "tab:blue"          # the samples, in both panels
RAW_FIT_COLOR, CAL_FIT_COLOR = "darkred", "navy"      # the fitted model of each, in both
PLOT_MAX_POINTS = 4000


def fitted_surface(fit: MagFit, n_u: int = 30, n_v: int = 15):
    """The fitted model in raw coordinates, as an (n_v, n_u) wireframe grid X, Y, Z: the points
    B_m = V + W b with |b| = B (4.26), i.e. the ellipsoid (a sphere for W = I) the raw samples
    should lie on, centred at the fitted hard iron V."""
    u, v = np.meshgrid(np.linspace(0.0, 2.0 * np.pi, n_u), np.linspace(0.0, np.pi, n_v))
    b = float(fit.field_strength)
    unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = np.asarray(fit.hard_iron, float) + b * unit @ np.asarray(fit.soft_iron, float).T
    return pts[..., 0], pts[..., 1], pts[..., 2]


def _drawn(points: np.ndarray, limit: int) -> np.ndarray:
    """Every k-th point so that at most `limit` are drawn (a scatter of 100,000 points costs
    seconds and shows nothing more)."""
    k = max(1, -(-len(points) // limit))
    return points[::k]


def mag_figure(points, fit: MagFit, max_points: int = PLOT_MAX_POINTS):
    """Before/after figure of a magnetometer fit (Figs. 13-16): left in 3-D, right the XY plane.
    Raw samples (red) with the fitted ellipsoid / sphere drawn at the fitted centre (the hard
    iron), calibrated samples (blue) with the sphere |B_c| = B at the origin; the same colours
    in both panels, axes in µT. Returns a matplotlib Figure (Agg canvas, no pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    pts = np.asarray(points, float)
    cal = fit.apply(pts)
    shown_raw, shown_cal = _drawn(pts, max_points), _drawn(cal, max_points)
    u = MAG_UNIT
    fig = Figure(figsize=(13, 5.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.scatter(shown_raw[:, 0], shown_raw[:, 1], shown_raw[:, 2], s=3, color=RAW_COLOR,
               label="raw")
    ax.scatter(shown_cal[:, 0], shown_cal[:, 1], shown_cal[:, 2], s=3, color=CAL_COLOR,
               label="calibrated")
    X, Y, Z = fitted_surface(fit)
    ax.plot_wireframe(X, Y, Z, color=RAW_FIT_COLOR, lw=0.4, alpha=0.6,
                      label="fit at the hard iron (raw)")
    ident = MagFit(fit.method, np.zeros(3), np.eye(3), np.eye(3), fit.field_strength,
                   fit.residual_rms, fit.n)
    X, Y, Z = fitted_surface(ident)
    ax.plot_wireframe(X, Y, Z, color=CAL_FIT_COLOR, lw=0.4, alpha=0.6,
                      label=f"|B| = {fit.field_strength:.3g} {u} (calibrated)")
    ax.set_xlabel(f"mx ({u})")
    ax.set_ylabel(f"my ({u})")
    ax.set_zlabel(f"mz ({u})")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("XYZ (Fig. 14 / 16)")
    a2 = fig.add_subplot(1, 2, 2)
    a2.plot(shown_raw[:, 0], shown_raw[:, 1], ".", ms=3, color=RAW_COLOR, label="raw")
    a2.plot(shown_cal[:, 0], shown_cal[:, 1], ".", ms=3, color=CAL_COLOR, label="calibrated")
    t = np.linspace(0.0, 2.0 * np.pi, 200)
    # the fitted model's section through the centre, and the calibrated circle |B_c| = B
    ring = fit.field_strength * np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], 1)
    raw_ring = fit.hard_iron + ring @ np.asarray(fit.soft_iron, float).T
    a2.plot(raw_ring[:, 0], raw_ring[:, 1], "--", lw=1.5, color=RAW_FIT_COLOR, zorder=3,
            label="fit at the hard iron")
    a2.plot(ring[:, 0], ring[:, 1], "--", lw=1.5, color=CAL_FIT_COLOR, zorder=3,
            label=f"|B| = {fit.field_strength:.3g} {u} about the origin")
    a2.plot(*fit.hard_iron[:2], "x", ms=10, mew=2, color=RAW_FIT_COLOR, zorder=4,
            label="hard iron (fitted centre)")
    a2.set_xlabel(f"mx ({u})")
    a2.set_ylabel(f"my ({u})")
    a2.set_aspect("equal", adjustable="datalim")
    a2.grid(alpha=0.3)
    a2.legend(loc="upper right", fontsize=8)
    a2.set_title("XY plane (Fig. 13 / 15)")
    drawn = "" if len(shown_raw) == len(pts) else f", {len(shown_raw)} drawn"
    fig.suptitle(f"magnetometer calibration: {fit.method}, {fit.n} points{drawn}, hard iron "
                 f"[{fit.hard_iron[0]:.3g}, {fit.hard_iron[1]:.3g}, {fit.hard_iron[2]:.3g}] "
                 f"{u}, residual RMS {fit.residual_rms:.3g} {u}")
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.1, top=0.88, wspace=0.1)
    return fig


def plot_mag(points, fit: MagFit, path) -> None:
    """mag_figure written to path (PNG); CalibrationError naming the file if it cannot be."""
    fig = mag_figure(points, fit)
    try:
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot write plot: {exc.strerror or exc}") from None
