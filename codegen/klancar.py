"""Klancar's nonlinear tracking controller (2.17) with gains scheduled for fixed poles (3.12)-(3.20).

Control law (2.17): v = v_r cos e_phi + K_x e_x,  w = w_r + K_phi sin e_phi + K_y e_y, where K_y
here is the whole gain on e_y inside w (the matrix element K_22 of (3.5); the thesis's (2.17)
writes it as K_y v_r with a constant K_y).

Derivation (re-done from (3.12), whose successors (3.13)/(3.16)/(3.18)/(3.19) are misprinted).
With K = [[K_x, 0, 0], [0, K_y, K_phi]] the closed loop A - B K of (3.5) has the characteristic
polynomial

    s^3 + (K_x + K_phi) s^2 + (K_x K_phi + v_r K_y + w_r^2) s + v_r K_x K_y + K_phi w_r^2.

Matching it to (s + 2 zeta w_n)(s^2 + 2 zeta w_n s + w_n^2)
= s^3 + 4 zeta w_n s^2 + (4 zeta^2 + 1) w_n^2 s + 2 zeta w_n^3 with K_x = K_phi = 2 zeta w_n:

    s^1:  4 zeta^2 w_n^2 + v_r K_y + w_r^2 = (4 zeta^2 + 1) w_n^2   =>  v_r K_y = w_n^2 - w_r^2
    s^0:  2 zeta w_n (v_r K_y + w_r^2) = 2 zeta w_n^3              (the same condition)

and w_n = sqrt(w_r^2 + g v_r^2) (3.20) gives K_y = g v_r = sign(v_r) g |v_r|. The poles are then
s_1 = -2 zeta w_n and s_{2,3} = -zeta w_n +- w_n sqrt(zeta^2 - 1) (3.17)-(3.19, sign corrected).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import KlancarCfg

CONVENTION = ("v = v_r cos e_phi + K_x e_x, w = w_r + K_phi sin e_phi + K_y e_y, "
              "e = R(phi)^T (p_r - p)")


@dataclass(frozen=True)
class KlancarParams:
    """Tuning of the scheduled controller (Table 1: zeta = 0.6, g = 40)."""
    zeta: float
    g: float


@dataclass(frozen=True)
class KlancarGains:
    """Gains at one operating point.

    Attributes
    ----------
    w_n : float
        natural frequency sqrt(w_r^2 + g v_r^2), rad/s.
    k_x, k_phi : float
        2 zeta w_n.
    k_y : float
        gain on e_y inside w, g v_r (rad/(m s)).
    """
    w_n: float
    k_x: float
    k_y: float
    k_phi: float

    def matrix(self) -> np.ndarray:
        """The linearized feedback as a 2x3 matrix K (u' = K e, closed loop A - B K)."""
        return np.array([[self.k_x, 0.0, 0.0], [0.0, self.k_y, self.k_phi]])


def params_from_config(cfg: KlancarCfg) -> KlancarParams:
    return KlancarParams(zeta=cfg.zeta, g=cfg.g)


def scheduled_gains(params: KlancarParams, v_r_m_s: float, w_r_rad_s: float) -> KlancarGains:
    """Gains (3.14)-(3.20) for the reference velocities (v_r, w_r).

    Parameters
    ----------
    params : KlancarParams
    v_r_m_s, w_r_rad_s : float
        feedforward velocities at this instant.

    Returns
    -------
    KlancarGains
        all zero when v_r = w_r = 0 (the reference stands still: nothing to track).
    """
    w_n = math.sqrt(w_r_rad_s * w_r_rad_s + params.g * v_r_m_s * v_r_m_s)
    k = 2.0 * params.zeta * w_n
    return KlancarGains(w_n=w_n, k_x=k, k_y=params.g * v_r_m_s, k_phi=k)


def design_poles(params: KlancarParams, w_n: float) -> np.ndarray:
    """The intended closed-loop poles: -2 zeta w_n and the roots of s^2 + 2 zeta w_n s + w_n^2."""
    z = params.zeta
    quad = np.roots([1.0, 2.0 * z * w_n, w_n * w_n])
    return np.concatenate(([-2.0 * z * w_n], quad))
