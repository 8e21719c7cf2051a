"""Disturbance profiles of 6.1.1-6.1.2: the 0.5 rad angular disturbance and the 0.5 m kicks.

A pulse moves a quantity (heading, or nav X/Y position) by `amount` over `duration_s` along a
normalised shape s(u), u = (t - t_s) / duration_s in [0, 1], s(0) = 0, s(1) = 1. The plant takes
the exact increments of s between its sub-steps, so the amount is applied exactly, and the
accelerometer sees amount * s''(u) / T^2 (the wheels see nothing: the robot is pushed).
"""
from __future__ import annotations

import math

import numpy as np

from .config import Pulse

TWO_PI = 2.0 * math.pi


def shape(profile: str, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(u), s'(u), s''(u) for u already clipped to [0, 1]."""
    u = np.asarray(u, dtype=float)
    if profile == "sine":
        # acceleration ~ sin(2 pi u): a push then an equal braking, rate ~ 1 - cos
        s = u - np.sin(TWO_PI * u) / TWO_PI
        ds = 1.0 - np.cos(TWO_PI * u)
        dds = TWO_PI * np.sin(TWO_PI * u)
    elif profile == "bang-bang":
        lo = u < 0.5
        s = np.where(lo, 2.0 * u * u, 1.0 - 2.0 * (1.0 - u) ** 2)
        ds = np.where(lo, 4.0 * u, 4.0 * (1.0 - u))
        dds = np.where(lo, 4.0, -4.0)
    elif profile == "box":
        # constant rate: the acceleration is impulsive, so this is allowed for rotations only
        s = u.copy()
        ds = np.ones_like(u)
        dds = np.zeros_like(u)
    else:
        raise ValueError(f"unknown pulse profile {profile!r}")
    return s, ds, dds


def _u(p: Pulse, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_s, dtype=float)
    raw = (t - p.t_s) / p.duration_s
    inside = (raw > 0.0) & (raw < 1.0)
    return np.clip(raw, 0.0, 1.0), inside


def displacement(p: Pulse, t_s: np.ndarray) -> np.ndarray:
    """Amount applied up to t: shape (len(t), len(amount))."""
    u, _ = _u(p, t_s)
    s, _, _ = shape(p.profile, u)
    return s[..., None] * p.amount


def rate(p: Pulse, t_s: np.ndarray) -> np.ndarray:
    """d/dt of the displacement at t (zero outside the pulse)."""
    u, inside = _u(p, t_s)
    _, ds, _ = shape(p.profile, u)
    return np.where(inside, ds, 0.0)[..., None] * p.amount / p.duration_s


def accel(p: Pulse, t_s: np.ndarray) -> np.ndarray:
    """d2/dt2 of the displacement at t (zero outside the pulse)."""
    u, inside = _u(p, t_s)
    _, _, dds = shape(p.profile, u)
    return np.where(inside, dds, 0.0)[..., None] * p.amount / p.duration_s ** 2


def peak_accel(p: Pulse) -> float:
    """Largest |acceleration| of the pulse (per unit of |amount|), for reports."""
    u = np.linspace(0.0, 1.0, 2001)[1:-1]
    _, _, dds = shape(p.profile, u)
    return float(np.max(np.abs(dds)) * np.linalg.norm(p.amount) / p.duration_s ** 2)


class DisturbanceTable:
    """All pulses of a run sampled on the plant's sub-step grid, precomputed once.

    turn_inc[j]: heading added during sub-step j (rad); kick_inc[j]: nav (x, y) added during
    sub-step j (m); kick_vel[i]: nav velocity of the push at IMU sample i (m/s).
    """

    def __init__(self, turn: Pulse | None, kicks: tuple[Pulse, ...], n_samples: int,
                 substeps: int, dt_s: float):
        n_sub = (n_samples - 1) * substeps
        t_sub = np.arange(n_sub + 1) * (dt_s / substeps)
        t_smp = np.arange(n_samples) * dt_s
        self.turn_inc = np.zeros(n_sub)
        self.turn_rate = np.zeros(n_samples)
        if turn is not None:
            self.turn_inc = np.diff(displacement(turn, t_sub)[:, 0])
            self.turn_rate = rate(turn, t_smp)[:, 0]
        self.kick_inc = np.zeros((n_sub, 2))
        self.kick_vel = np.zeros((n_samples, 2))
        for k in kicks:
            self.kick_inc += np.diff(displacement(k, t_sub), axis=0)
            self.kick_vel += rate(k, t_smp)
        self.any_turn = bool(np.any(self.turn_inc))
        self.any_kick = bool(np.any(self.kick_inc))
