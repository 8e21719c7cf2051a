"""Figures of merit of one closed-loop run (chapter 6): tracking error of the true pose against
the reference, estimate errors, the kicks as the feedback pose registered them (kicks[].detected_m:
its change over the push minus the robot's own wheel motion; accel_channel_m: the
accelerometer displacement channel alone), saturation.

Tracking and estimate errors are taken at the control ticks: the reference and the feedback pose
are computed there from sample k, so truth[k] is exactly the pose they describe. A run that
produced a NaN, latched a fault or ran further than sim.metrics.divergence_m from the reference
or from the truth is "diverged": its numeric metrics are None (null in JSON), never a number
that looks fine.
"""
from __future__ import annotations

import math

import numpy as np

from . import disturbances as dist

METRIC_KEYS = ("rms_tracking_error_m", "max_tracking_error_m", "final_error_m", "yaw_rmse_rad",
               "position_estimate_rmse_m", "saturated_fraction", "rms_control_error_m")


def fmt(v) -> str:
    """A metric value as the run commands print it: null, 4 decimals for a float."""
    if v is None:
        return "null"
    if isinstance(v, float):
        return f"{v:.4f}"
    return str(v)


def summary_lines(m: dict) -> list[str]:
    """The lines simulate, pil and twin print for a run's metrics (DIVERGED first if so)."""
    head = [f"  DIVERGED: {m['diverged_reason']}"] if m["diverged"] else []
    return head + [f"  {k:28s} {fmt(m[k])}" for k in METRIC_KEYS]


def wrap(a):
    """Angle(s) to [-pi, pi): (a + pi) mod 2 pi - pi. When every a + pi is already in
    [0, 2 pi) (angle errors nearly always are) the mod returns it unchanged, so it is skipped
    (the mod is most of the cost: a sweep wraps five run-length arrays per run); same bits."""
    x = np.asarray(a) + math.pi
    if x.size and np.min(x) >= 0.0 and np.max(x) < 2.0 * math.pi:
        return x - math.pi
    return x % (2.0 * math.pi) - math.pi


def _rms(x: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def _rms_wrapped(d: np.ndarray):
    """_rms(wrap(d)) for a fresh float64 array d (overwritten: wrap and square in place, the
    same operations, so the same bits, without run-length temporaries); for a (k, n) d the k
    rows' values as a list (each row's mean is the same pairwise sum as a 1-D one's)."""
    if not d.shape[-1]:
        return float("nan") if d.ndim == 1 else [float("nan")] * d.shape[0]
    np.add(d, math.pi, out=d)
    if np.min(d) >= 0.0 and np.max(d) < 2.0 * math.pi:
        np.subtract(d, math.pi, out=d)
    else:
        d = d % (2.0 * math.pi) - math.pi
    ms = np.mean(np.square(d, out=d), axis=-1)
    return float(math.sqrt(ms)) if d.ndim == 1 else [float(math.sqrt(v)) for v in ms]


def _all_finite(x: np.ndarray) -> bool:
    """np.all(np.isfinite(x)) for a record field, one component at a time: a (n, k) field of a
    record array is strided, and a ufunc over it runs its inner loop k elements at a time (the
    nonfinite check was a quarter of compute())."""
    if x.ndim == 1:
        return bool(np.isfinite(x).all())
    return all(np.isfinite(x[:, j]).all() for j in range(x.shape[1]))


def _finite(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def feedback_displacement(pose_fb: np.ndarray, pose_odo: np.ndarray, ctl: np.ndarray, i0: int,
                          i1: int) -> np.ndarray:
    """What the feedback pose registered of a push over samples [i0, i1] (issue 10): its change
    minus the robot's own wheel motion, i.e. the signed distance of every odometry step (along
    the odometry's mid-step heading) turned by the feedback's own heading at that step."""
    k = ctl[(ctl >= i0) & (ctl <= i1)]
    if len(k) < 2:
        return np.zeros(2)
    odo = pose_odo[k]                   # the ticks' rows once (the record fields are strided)
    half = 0.5 * np.diff(odo[:, 2])
    dp = np.diff(odo[:, :2], axis=0)
    mid = odo[:-1, 2] + half
    dist = dp[:, 0] * np.cos(mid) + dp[:, 1] * np.sin(mid)
    hf = pose_fb[k[1:], 2] - half
    own = np.array([np.sum(dist * np.cos(hf)), np.sum(dist * np.sin(hf))])
    return (pose_fb[k[-1], :2] - pose_fb[k[0], :2]) - own


_PEAK: dict[tuple, float] = {}


def _peak_accel(p) -> float:
    """dist.peak_accel(p), cached by the pulse (a sweep meets the same kicks every run)."""
    key = (p.t_s, p.duration_s, p.profile, tuple(np.asarray(p.amount, float).tolist()))
    v = _PEAK.get(key)
    if v is None:
        v = _PEAK[key] = round(dist.peak_accel(p), 6)
    return v


_FIELDS = ("pose_fb", "pose_ref", "yaw_rad", "accel_disp_m", "wheel_rad_s")   # finite or diverged
_SOURCES = {"fused": "yaw_rad", "gyro": "gyro_yaw_rad", "mag": "mag_yaw_rad"}


def _columns_numpy(rec, truth) -> dict:
    """What compute needs of the records, from their fields (any record array)."""
    ctl = np.flatnonzero(rec["control_ran"] != 0)
    ref = rec["pose_ref"][ctl]
    fb = rec["pose_fb"][ctl]
    tr = truth[ctl]
    yaw_true = truth[:, 2]
    d = np.empty((len(_SOURCES), len(yaw_true)))     # the three as rows: wrapped in one go
    for row, f in zip(d, _SOURCES.values()):
        np.subtract(rec[f], yaw_true, out=row)
    return {"ctl": ctl, "track": np.hypot(tr[:, 0] - ref[:, 0], tr[:, 1] - ref[:, 1]),
            "est": np.hypot(tr[:, 0] - fb[:, 0], tr[:, 1] - fb[:, 1]),
            "yaw_e": fb[:, 2] - tr[:, 2], "odo_e": rec["pose_odo"][ctl, 2] - tr[:, 2],
            "running": rec["state"][ctl] == 1, "saturated": rec["saturated"][ctl],
            "faults": int(np.bitwise_or.reduce(rec["faults"].astype(np.int64))),
            "nonfinite": not all(_all_finite(rec[f]) for f in _FIELDS), "yaw_d": d}


def _columns_c(rec, truth) -> dict | None:
    """The same values in one C pass over the records (host/simc/sim_plant.c
    sim_record_scan: the same float32 -> float64 conversions and subtractions, so the same
    bits; about 2.4 -> 1.4 M instructions of compute for an l-curves run). None when the
    records are not the core's C-contiguous app_output_t array or the C core is not built."""
    try:
        from host.core import ffi, lib
        from host.core.app import OUTPUT_DTYPE
    except Exception:           # no compiler, no build: the NumPy columns  # noqa: BLE001
        return None
    if (rec.dtype != OUTPUT_DTYPE or not rec.flags.c_contiguous or truth.dtype != np.float64
            or truth.shape != (len(rec), 3) or not hasattr(lib, "sim_record_scan")):
        return None
    n = len(rec)
    truth = np.ascontiguousarray(truth)
    d = np.empty((len(_SOURCES), n))
    ctl = np.empty(n, dtype=np.int64)
    cols = np.empty((6, n))
    faults = ffi.new("uint32_t *")
    bad = ffi.new("uint8_t *")
    m = lib.sim_record_scan(ffi.cast("const app_output_t *", ffi.from_buffer(rec)), n,
                            ffi.cast("const double *", ffi.from_buffer(truth)),
                            ffi.cast("double *", ffi.from_buffer(d)),
                            ffi.cast("int64_t *", ffi.from_buffer(ctl)),
                            ffi.cast("double *", ffi.from_buffer(cols)), faults, bad)
    c = cols[:, :m]
    return {"ctl": ctl[:m], "track": c[0], "est": c[1], "yaw_e": c[2], "odo_e": c[3],
            "running": c[4] == 1, "saturated": c[5],
            "faults": int(faults[0]), "nonfinite": bool(bad[0]), "yaw_d": d}


def compute(res, use_c: bool = True) -> dict:
    """Metrics of a host.sim.runner.SimResult as a JSON-ready dict. use_c: read the records
    in one C pass when they are the core's (the same numbers; False: from the NumPy fields,
    what the tests compare it with)."""
    cfg = res.cfg
    rec = res.rec
    truth = res.truth
    dt = cfg.imu_dt_s
    col = (_columns_c(rec, truth) if use_c else None) or _columns_numpy(rec, truth)
    ctl = col["ctl"]
    track, est = col["track"], col["est"]
    yaw_err = wrap(col["yaw_e"])
    running = col["running"]

    out: dict = {
        "scenario": res.scenario, "controller": res.controller, "feedback": res.feedback,
        "engine": res.engine, "seed": res.seed, "duration_s": round(float(res.t[-1]), 6),
        "n_samples": int(len(rec)),
    }
    faults = col["faults"]
    nonfinite = col["nonfinite"]
    far = (not nonfinite) and (np.max(track) > cfg.divergence_m or np.max(est) > cfg.divergence_m)
    diverged = bool(nonfinite or far or faults)
    reason = []
    if nonfinite:
        reason.append("non-finite estimate or command")
    if far:
        reason.append(f"error beyond sim.metrics.divergence_m = {cfg.divergence_m:g} m")
    if faults:
        reason.append(f"core fault bits 0x{faults:x}")
    out["diverged"] = diverged
    out["diverged_reason"] = "; ".join(reason) or None
    out["faults"] = faults

    # yaw of every source against the truth, at every sample
    yaw_src = dict(zip(_SOURCES, _rms_wrapped(col["yaw_d"])))
    yaw_src["odometry"] = _rms_wrapped(col["odo_e"])     # (a fresh array or row: overwritten)

    fb_all = rec["pose_fb"]
    odo_all = rec["pose_odo"]
    kicks = []
    for p in cfg.kicks:
        i0 = max(0, int(math.floor(p.t_s / dt)))
        i_end = int(math.ceil((p.t_s + p.duration_s + cfg.kick_settle_s) / dt))
        i1 = min(len(rec) - 1, i_end)
        if i0 >= len(rec) - 1:
            continue
        full_m = float(np.linalg.norm(p.amount))
        # A push the run ends inside of moved the robot only by what it applied until then
        # (the plant applies the same profile): that, not its full amount, is what a feedback
        # could register. "complete": it ended and settled within the run.
        complete = i_end <= len(rec) - 1
        true_m = full_m if complete else float(
            np.linalg.norm(dist.displacement(p, np.array([float(res.t[i1])]))[0]))
        d = feedback_displacement(fb_all, odo_all, ctl, i0, i1)
        a = rec["accel_disp_m"][i1] - rec["accel_disp_m"][i0]
        u = p.amount / full_m if full_m > 0 else np.zeros(2)
        kicks.append({"t": p.t_s, "true_m": true_m, "complete": complete,
                      "detected_m": None if diverged else _finite(d @ u),
                      "detected_xy_m": None if diverged else [_finite(d[0]), _finite(d[1])],
                      "accel_channel_m": None if diverged else _finite(a @ u),
                      "peak_accel_m_s2": _peak_accel(p)})
    out["kicks"] = kicks

    ang = None
    if cfg.turn is not None and cfg.turn.t_s + cfg.turn.duration_s + 7.0 < res.t[-1]:
        a = cfg.turn.t_s + cfg.turn.duration_s + 2.0
        sel = (res.t[ctl] >= a) & (res.t[ctl] < a + 5.0)
        ang = {"t": cfg.turn.t_s, "true_rad": float(cfg.turn.amount[0]),
               "heading_estimate_error_after_rad":
                   None if diverged else _finite(np.mean(np.abs(yaw_err[sel])))}
    out["angular_disturbance"] = ang

    sat = col["saturated"][running]
    vals = {
        "rms_tracking_error_m": _rms(track),
        "max_tracking_error_m": float(np.max(track)),
        "final_error_m": float(track[-1]),
        "yaw_rmse_rad": _rms(yaw_err),
        "position_estimate_rmse_m": _rms(est),
        "saturated_fraction": float(np.mean(sat != 0)) if len(sat) else 0.0,
        # the reference against the feedback pose: the part of the error the controller acts
        # on (the rest, feedback against truth, is position_estimate_rmse_m)
        "rms_control_error_m": _rms(np.hypot(*(rec["pose_ref"][ctl, :2].astype(float)
                                               - rec["pose_fb"][ctl, :2]).T)),
    }
    for k in METRIC_KEYS:
        out[k] = None if diverged else _finite(vals[k])
    out["yaw_rmse_by_source_rad"] = {k: (None if diverged else _finite(v))
                                     for k, v in yaw_src.items()}
    out["wall_s"] = round(res.wall_s, 4)
    out["realtime_factor"] = round(float(res.t[-1]) / res.wall_s, 1) if res.wall_s > 0 else None
    return out
