"""LQR gain scheduling on the host side: the table of codegen/lqr.design_schedule into the C
core's lqr_schedule_t, and the same bilinear, clamped lookup in float64 for the reference
(host/reference/motion.py). The core's lookup is firmware/core/src/control.c
control_scheduled_gain; tests/test_schedule.py checks both against SciPy's
RegularGridInterpolator."""
from __future__ import annotations

import numpy as np


def fill(dst, sched) -> None:
    """codegen.lqr.LqrSchedule (or None: scheduling off) -> lqr_schedule_t (float32)."""
    from host.core import ffi
    from host.errors import UserError

    if sched is None or not sched.enabled:
        dst.enabled = 0
        return
    nv, nw = len(sched.v_m_s), len(sched.w_rad_s)
    cap = ffi.sizeof(dst.K) // ffi.sizeof("float")
    if nv * nw * 6 > cap:
        raise UserError(f"lqr.schedule_v_points x schedule_w_points = {nv} x {nw} exceeds the "
                        f"core's table ({cap // 6} points, from the generated lqr_gain.h): "
                        "run `python -m codegen` with this config")
    dst.enabled = 1
    dst.nv, dst.nw = nv, nw
    dst.v0_m_s, dst.inv_dv_s_m = float(sched.v_m_s[0]), sched.inv_dv
    dst.w0_rad_s, dst.inv_dw_s_rad = float(sched.w_rad_s[0]), sched.inv_dw
    flat = np.asarray(sched.K, float).reshape(-1)
    dst.K[0:len(flat)] = [float(v) for v in flat]


def _cell(x: float, x0: float, inv: float, n: int) -> tuple[int, float]:
    if n < 2:
        return 0, 0.0
    f = (x - x0) * inv
    if not f > 0.0:
        f = 0.0
    elif f > n - 1:
        f = float(n - 1)
    i = min(int(f), n - 2)
    return i, f - i


def gain(sched, v_r: float, w_r: float) -> np.ndarray:
    """The scheduled 2x3 gain at (v_r, w_r), float64, clamped into the grid."""
    nv, nw = len(sched.v_m_s), len(sched.w_rad_s)
    iv, tv = _cell(v_r, sched.v_m_s[0], sched.inv_dv, nv)
    iw, tw = _cell(w_r, sched.w_rad_s[0], sched.inv_dw, nw)
    K = np.asarray(sched.K, float)
    if nw < 2:                      # over v_r only
        return K[iv, 0] + tv * (K[iv + 1, 0] - K[iv, 0])
    a = K[iv, iw] + tw * (K[iv, iw + 1] - K[iv, iw])
    b = K[iv + 1, iw] + tw * (K[iv + 1, iw + 1] - K[iv + 1, iw])
    return a + tv * (b - a)
