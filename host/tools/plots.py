"""PNG figures of the simulation, one function per thesis figure (matplotlib, Agg backend).

fig_yaw: Fig. 19 (gyro-only / magnetometer-only / fused / true yaw); fig_accel: Figs. 20-21
(accelerometer position estimate through the kicks); fig_xy: Figs. 22, 25, 28; fig_velocities:
23, 26, 29; fig_errors: 24, 27, 30; fig_kf_modes: Fig. 40 (steady-state vs recursive yaw KF).
Every function takes SimResult(s) and a path, writes one PNG and returns the path.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from host.sim import disturbances as D  # noqa: E402
from host.sim.metrics import wrap  # noqa: E402

FB_LABEL = {"odometry": "Odometry", "gm": "Odometry$_{GM}$", "agm": "Odometry$_{AGM}$",
            "truth": "true pose", "ekf": "pose EKF"}
DPI = 110


def _save(fig, path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _events(ax, res):
    cfg = res.cfg
    if cfg.turn is not None:
        ax.axvline(cfg.turn.t_s, color="0.6", ls=":", lw=1)
    for k in cfg.kicks:
        ax.axvline(k.t_s, color="0.8", ls="--", lw=1)


def _title(res, what):
    return f"{what} - {res.scenario}, {res.controller.upper()}, feedback {res.feedback}"


def fig_yaw(res, path) -> Path:
    """Fig. 19: yaw from the gyro alone, the magnetometer alone, the fused KF and the truth."""
    r = res.rec
    t = res.t
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t, np.unwrap(r["mag_yaw_rad"]), color="tab:orange", lw=0.6, alpha=0.7,
            label="magnetometer only (4.23)")
    ax.plot(t, np.unwrap(r["gyro_yaw_rad"]), color="tab:green", lw=1.2, label="gyro only (5.17)")
    ax.plot(t, np.unwrap(r["pose_odo"][:, 2]), color="tab:purple", lw=1.0, ls="--",
            label="odometry")
    ax.plot(t, np.unwrap(r["yaw_rad"]), color="tab:blue", lw=1.4, label="fused KF (5.19)")
    ax.plot(t, res.truth[:, 2], color="k", lw=1.2, ls="-.", label="true")
    _events(ax, res)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("yaw $\\phi$ (rad)")
    ax.set_title(_title(res, "Yaw estimates (Fig. 19)"))
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_accel(res, path, ideal_disp: np.ndarray | None = None) -> Path:
    """Figs. 20-21: accelerometer position estimate on nav X and Y against the true pushes."""
    cfg = res.cfg
    t = res.t
    disp = res.rec["accel_disp_m"]
    true = np.zeros((len(t), 2))
    for k in cfg.kicks:
        true += D.displacement(k, t)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("X^n (Fig. 20)", "Y^n (Fig. 21)"))):
        ax.plot(t, true[:, i], color="k", lw=1.2, label="true push displacement")
        ax.plot(t, disp[:, i], color="tab:blue", lw=1.2, label="accelerometer KF + ZVU (core)")
        if ideal_disp is not None:
            ax.plot(t, ideal_disp[:, i], color="tab:red", lw=1.0, ls="--",
                    label="same KF, ideal level frame")
        _events(ax, res)
        ax.set_ylabel(f"$\\delta$ position {name} (m)")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(_title(res, "Accelerometer position estimate"))
    return _save(fig, path)


def fig_xy(results: dict, path, main_feedback: str = "agm") -> Path:
    """Figs. 22/25/28: left, one run with every estimate (as the thesis draws it); right, the
    true path under each feedback."""
    main = results.get(main_feedback) or next(iter(results.values()))
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5.5))
    r = main.rec
    ctl = r["control_ran"] != 0
    a.plot(r["pose_ref"][ctl, 0], r["pose_ref"][ctl, 1], "k--", lw=1.2, label="reference")
    a.plot(main.truth[:, 0], main.truth[:, 1], "k", lw=1.5, label="actual robot")
    for f, c in (("pose_odo", "tab:purple"), ("pose_gm", "tab:green"), ("pose_agm", "tab:blue")):
        lab = {"pose_odo": "Odometry", "pose_gm": "Odometry$_{GM}$",
               "pose_agm": "Odometry$_{AGM}$"}[f]
        a.plot(r[f][ctl, 0], r[f][ctl, 1], color=c, lw=1.0, label=f"{lab} estimate")
    a.set_title(f"{main.scenario}, {main.controller.upper()}, feedback {main.feedback}")
    b.plot(r["pose_ref"][ctl, 0], r["pose_ref"][ctl, 1], "k--", lw=1.2, label="reference")
    for fb, res in results.items():
        b.plot(res.truth[:, 0], res.truth[:, 1], lw=1.2, label=f"true path, {FB_LABEL[fb]} feedback")
    b.set_title(f"{main.scenario}, {main.controller.upper()}: true path per feedback")
    for ax in (a, b):
        ax.set_xlabel("X (m)")
        ax.set_ylabel("Y (m)")
        ax.axis("equal")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def fig_velocities(res, path) -> Path:
    """Figs. 23/26/29: commanded v and w (after saturation) with the feedforward."""
    r = res.rec
    ctl = r["control_ran"] != 0
    t = res.t[ctl]
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a.step(t, r["v_m_s"][ctl], where="post", color="tab:blue", label="command v")
    a.step(t, r["v_ff_m_s"][ctl], where="post", color="k", ls="--", lw=1, label="feedforward $v_r$")
    a.plot(res.t, 0.5 * res.cfg.wheel_radius_m * res.wheel_rad_s.sum(1), color="tab:orange",
           lw=0.8, label="actual (wheel lag)")
    a.set_ylabel("v (m/s)")
    b.step(t, r["w_rad_s"][ctl], where="post", color="tab:blue", label="command $\\omega$")
    b.step(t, r["w_ff_rad_s"][ctl], where="post", color="k", ls="--", lw=1,
           label="feedforward $\\omega_r$")
    b.set_ylabel("$\\omega$ (rad/s)")
    b.set_xlabel("time (s)")
    for ax in (a, b):
        _events(ax, res)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    a.set_title(_title(res, "Velocities"))
    return _save(fig, path)


def true_errors(res) -> np.ndarray:
    """(2.12) with the true pose: e = R(phi)^T (p_ref - p), at the control ticks."""
    r = res.rec
    ctl = r["control_ran"] != 0
    ref = r["pose_ref"][ctl].astype(float)
    tr = res.truth[ctl]
    c, s = np.cos(tr[:, 2]), np.sin(tr[:, 2])
    dx, dy = ref[:, 0] - tr[:, 0], ref[:, 1] - tr[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap(ref[:, 2] - tr[:, 2])], 1)


def fig_errors(res, path) -> Path:
    """Figs. 24/27/30: e_x, e_y, e_phi as the controller saw them and as they truly were."""
    r = res.rec
    ctl = r["control_ran"] != 0
    t = res.t[ctl]
    et = true_errors(res)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("$e_x$ (m)", "$e_y$ (m)", "$e_\\phi$ (rad)"))):
        ax.plot(t, r["e"][ctl, i], color="tab:blue", lw=1.0, label="seen by the controller")
        ax.plot(t, et[:, i], color="k", lw=1.0, ls="--", label="true")
        _events(ax, res)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(_title(res, "Errors (2.12)"))
    return _save(fig, path)


def fig_kf_modes(steady, recursive, path) -> Path:
    """Fig. 40: fused yaw of the steady-state and the recursive KF on the same stream."""
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a.plot(steady.t, np.unwrap(steady.rec["yaw_rad"]), color="tab:blue", lw=1.4,
           label="steady-state KF")
    a.plot(recursive.t, np.unwrap(recursive.rec["yaw_rad"]), color="tab:red", lw=1.0, ls="--",
           label="recursive KF")
    a.plot(steady.t, steady.truth[:, 2], color="k", lw=1.0, ls="-.", label="true")
    a.set_ylabel("yaw (rad)")
    a.legend(loc="best", fontsize=8)
    d = wrap(recursive.rec["yaw_rad"].astype(float) - steady.rec["yaw_rad"])
    b.plot(steady.t, d, color="tab:purple", lw=1.0, label="recursive - steady")
    b.set_ylabel("difference (rad)")
    b.set_xlabel("time (s)")
    b.legend(loc="best", fontsize=8)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    a.set_title(f"Steady-state vs recursive yaw KF (Fig. 40) - {steady.scenario}, "
                f"{steady.controller.upper()}, feedback {steady.feedback}")
    return _save(fig, path)


def run_figures(res, out_dir) -> list[Path]:
    """The single-run figures of `simulate --plot DIR`."""
    out = Path(out_dir)
    stem = f"{res.scenario}_{res.controller}_{res.feedback}"
    return [fig_yaw(res, out / f"{stem}_yaw.png"),
            fig_accel(res, out / f"{stem}_accel.png"),
            fig_xy({res.feedback: res}, out / f"{stem}_xy.png", res.feedback),
            fig_velocities(res, out / f"{stem}_velocities.png"),
            fig_errors(res, out / f"{stem}_errors.png")]


# a plotted telemetry value beyond this is no robot's (poses in m, angles in rad, rates):
# the axes would be scaled to it and every real curve flattened to a line
LOG_VALUE_LIMIT = 1e6


def check_log_values(d: dict, columns, path) -> list[str]:
    """Warnings (one line each) for plotted columns that are NaN on every row or hold
    infinite or out-of-range (|x| > LOG_VALUE_LIMIT) values; UserError when no column has a
    single finite in-range value (nothing to draw)."""
    from host.errors import UserError

    warn, usable = [], 0
    nan_cols, wild = [], []
    for c in columns:
        v = np.asarray(d[c], float)
        fin = np.isfinite(v)
        ok = fin & (np.abs(np.where(fin, v, 0.0)) <= LOG_VALUE_LIMIT)
        if ok.any():
            usable += 1
        if not fin.any():
            nan_cols.append(c)
        elif not ok.all() and (fin.any()):
            bad = ~ok & ~np.isnan(v)
            if bad.any():
                wild.append(f"{c} ({int(bad.sum())} rows, e.g. {v[bad][0]:.3g})")
    if not usable:
        raise UserError(f"{path}: nothing to plot: every plotted column is NaN, infinite or "
                        f"beyond +-{LOG_VALUE_LIMIT:g} on every row")
    if nan_cols:
        warn.append(f"warning: {path}: column(s) {', '.join(nan_cols)} are NaN on every row: "
                    "their curves are empty")
    if wild:
        warn.append(f"warning: {path}: infinite or out-of-range values (|x| > "
                    f"{LOG_VALUE_LIMIT:g}) left out of the plots: {'; '.join(wild)}")
    return warn


def envelope_index(series, bins: int = 1500) -> np.ndarray:
    """Indices to draw long series with: in each of `bins` equal bins, the first sample and
    every series' minimum, maximum and first NaN (so spikes, steps and gaps survive), plus the
    last sample. A 1,000-pixel-wide figure cannot show more; drawing 100,000 points per curve
    costs matplotlib most of a second per figure. Short series are returned whole."""
    series = [np.asarray(s, float) for s in series]
    n = len(series[0]) if series else 0
    if n <= 4 * bins:
        return np.arange(n)
    k = -(-n // bins)
    m = (n // k) * k
    base = np.arange(0, m, k)
    idx = [base, np.arange(m, n), np.array([n - 1])]
    for y in series:
        Y = y[:m].reshape(-1, k)
        nan = np.isnan(Y)
        idx.append(base + np.argmin(np.where(nan, np.inf, Y), axis=1))
        idx.append(base + np.argmax(np.where(nan, -np.inf, Y), axis=1))
        if nan.any():
            rows = np.flatnonzero(nan.any(axis=1))
            idx.append(base[rows] + np.argmax(nan[rows], axis=1))
    return np.unique(np.concatenate(idx))


def thin(mask, series, bins: int = 1500) -> np.ndarray:
    """envelope_index over the rows selected by mask (bool array), as indices of all rows."""
    rows = np.flatnonzero(mask)
    return rows[envelope_index([np.asarray(s)[rows] for s in series], bins)]
