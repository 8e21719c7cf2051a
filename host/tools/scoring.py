"""Orientation error scoring of an estimate against a truth quaternion, as the BROAD benchmark
defines it (D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD - A Benchmark for Robust Inertial
Orientation Estimation", Data 6(7):72, 2021, doi:10.3390/data6070072).

Both quaternions are [w, x, y, z] and rotate body coordinates into a navigation frame whose z
axis points up. The truth's heading is tied to its own frame (a motion-capture room, or ENU),
the estimate's to magnetic north (NWU here): one constant heading offset, the circular mean of
the heading error over the scored samples, is removed before comparing, so any z-up frame
works for either side.

The error q_e = q_est * conj(q_ref) is a rotation of the navigation frame. It splits into a
twist about the vertical (the heading error) and the remaining swing about a horizontal axis
(the inclination error): q_e = swing * twist. Scored: the RMS, in degrees, over the samples
with truth (and, where given, a true `movement` flag) of the total rotation angle of q_e, of the
heading angle and of the inclination angle.
"""
from __future__ import annotations

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of [w, x, y, z] quaternions (broadcast over leading axes)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_about_z(angle_rad) -> np.ndarray:
    """Rotation(s) by angle_rad about the navigation z axis."""
    h = 0.5 * np.asarray(angle_rad, float)
    z = np.zeros_like(h)
    return np.stack([np.cos(h), z, z, np.sin(h)], axis=-1)


def _normalise(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def error_angles(q_e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(total, heading, inclination) angles in rad of navigation-frame error rotations.

    heading is signed in (-pi, pi]; total and inclination are in [0, pi]."""
    q = _normalise(np.asarray(q_e, float))
    w, z = q[..., 0], q[..., 3]
    total = 2.0 * np.arccos(np.clip(np.abs(w), 0.0, 1.0))
    heading = 2.0 * np.arctan2(z, w)
    heading = (heading + np.pi) % (2.0 * np.pi) - np.pi
    inclination = 2.0 * np.arccos(np.clip(np.hypot(w, z), 0.0, 1.0))
    return total, heading, inclination


def orientation_errors(q_est, q_ref, movement=None) -> dict:
    """BROAD scoring of estimate against truth (both (n, 4), [w, x, y, z], body -> z-up nav).

    Samples whose truth is not finite, and with movement given those where it is 0, are not
    scored. Returns RMS errors in degrees (total, heading, inclination), the removed heading
    offset in degrees and the number of scored samples. ValueError when nothing can be scored.
    """
    q_est = np.asarray(q_est, float)
    q_ref = np.asarray(q_ref, float)
    if q_est.ndim != 2 or q_est.shape[1] != 4 or q_ref.shape != q_est.shape:
        raise ValueError(f"need two (n, 4) quaternion arrays, got {q_est.shape} and {q_ref.shape}")
    use = np.all(np.isfinite(q_ref), axis=1) & np.all(np.isfinite(q_est), axis=1)
    if movement is not None:
        movement = np.asarray(movement)
        if movement.shape != (len(q_est),):
            raise ValueError(f"movement has shape {movement.shape}, expected ({len(q_est)},)")
        use &= movement.astype(float) > 0.5
    n = int(np.count_nonzero(use))
    if n == 0:
        raise ValueError("no sample to score (no finite truth inside the movement phase)")
    q_e = quat_mul(_normalise(q_est[use]), quat_conj(_normalise(q_ref[use])))
    _, heading, _ = error_angles(q_e)
    offset = float(np.arctan2(np.mean(np.sin(heading)), np.mean(np.cos(heading))))
    q_e = quat_mul(quat_about_z(-offset), q_e)
    total, heading, inclination = error_angles(q_e)

    def rms_deg(x):
        return float(np.degrees(np.sqrt(np.mean(np.square(x)))))

    return {"total_deg": rms_deg(total), "heading_deg": rms_deg(heading),
            "inclination_deg": rms_deg(inclination),
            "heading_offset_deg": float(np.degrees(offset)), "n_scored": n}


class Scorer:
    """orientation_errors over a stream fed chunk by chunk (replay, evaluate): keeps only the
    heading error and the inclination angle of each scored sample (two float64: 16 bytes per
    scored sample), since removing a heading offset leaves the inclination unchanged and turns
    the heading error by the offset, cos(total'/2) = cos(incl/2) |cos((heading - offset)/2)|."""

    def __init__(self):
        self._h: list[np.ndarray] = []
        self._i: list[np.ndarray] = []

    def add(self, q_est, q_ref, movement=None) -> None:
        q_est = np.asarray(q_est, float)
        q_ref = np.asarray(q_ref, float)
        use = np.all(np.isfinite(q_ref), axis=1) & np.all(np.isfinite(q_est), axis=1)
        if movement is not None:
            use &= np.asarray(movement, float) > 0.5
        if not use.any():
            return
        q_e = quat_mul(_normalise(q_est[use]), quat_conj(_normalise(q_ref[use])))
        _, heading, incl = error_angles(q_e)
        self._h.append(heading)
        self._i.append(incl)

    def result(self) -> dict:
        """The dict of orientation_errors; ValueError when nothing was scored."""
        if not self._h:
            raise ValueError("no sample to score (no finite truth inside the movement phase)")
        h = np.concatenate(self._h)
        incl = np.concatenate(self._i)
        offset = float(np.arctan2(np.mean(np.sin(h)), np.mean(np.cos(h))))
        h = (h - offset + np.pi) % (2.0 * np.pi) - np.pi
        total = 2.0 * np.arccos(np.clip(np.cos(0.5 * incl) * np.abs(np.cos(0.5 * h)), 0.0, 1.0))

        def rms_deg(x):
            return float(np.degrees(np.sqrt(np.mean(np.square(x)))))

        return {"total_deg": rms_deg(total), "heading_deg": rms_deg(h),
                "inclination_deg": rms_deg(incl), "heading_offset_deg": float(np.degrees(offset)),
                "n_scored": int(len(h))}
