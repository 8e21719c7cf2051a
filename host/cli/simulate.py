"""`simulate` (one closed-loop run of chapter 6) and `report` (every run, figures, report.md)."""
from __future__ import annotations

import argparse
import json
import math
import sys

from host.errors import UserError

SIM_EPILOG = """\
The plant is the unicycle (2.4) with a first-order wheel lag; the sensors are the gyro,
accelerometer and magnetometer models of 4.2 with the noise and bias of the config's [sim]
section, the encoders x4 quadrature. The disturbances of 6.1 are applied: a 0.5 rad turn at
10 s (seen by gyro and magnetometer, not by the wheels) and 0.5 m kicks along nav X at 20 s and
nav Y at 30 s (seen by the accelerometer only). --json prints one object with
rms_tracking_error_m, max_tracking_error_m, final_error_m, yaw_rmse_rad,
position_estimate_rmse_m, kicks [{t, true_m, detected_m}], saturated_fraction and diverged
(a diverged run has null metrics). Exit status 2 on bad input.

--log FILE.csv (or FILE.csv.gz) writes the sensor stream the core was fed, one row per IMU
sample, plain CSV with a header, so `python -m host replay FILE.csv` runs on it:
  t_s                 s
  gx,gy,gz ax,ay,az   rad/s, m/s^2: raw (before the config's [calibration]), IMU axes
  mx,my,mz            uT, raw (hard/soft iron of [sim.magnetometer] included)
  qw,qx,qy,qz         truth, unit quaternion IMU -> nav; nav is NWU: x = magnetic north,
                      y west, z up (the frame of host/baselines.py)
  x_m,y_m,z_m         truth position in nav, m (z_m = 0 on a level floor)
  yaw                 truth, rad: the Z-Y-X yaw of q (= the plant heading on a level floor)
  movement            1 while the reference trajectory runs, 0 in the sim.tail_s after it
The scenario's [sim.slope] (angle_deg, direction_deg) tilts the floor and [sim.motor_field]
adds a magnetic field proportional to the wheel speeds (both off in the shipped config).
--estimator NAME picks the core's attitude estimator (default: the config's)."""

REPORT_EPILOG = """\
Runs l-curves, square and s-curve with LQR and Klancar and all four feedbacks through the C core
(24 runs), plus the recursive yaw KF for Fig. 40 and the yaw baselines (x-io Fusion, Madgwick,
Mahony, gyro-only, magnetometer-only) on the same sensor streams, then writes DIR/report.md,
DIR/metrics.json and the figures (Figs. 19-30 and 40) as PNG."""


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", default=None,
                   help="config file (default: codegen/robot.toml)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="noise seed (default: sim.seed of the config)")


def register(sub) -> None:
    p = sub.add_parser(
        "simulate", help="one closed-loop simulation through the C core",
        description="Closed-loop simulation of the thesis experiments (chapter 6): plant, "
        "sensor models and disturbances around the C core (or its float64 reference).",
        epilog=SIM_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="l-curves", metavar="NAME",
                   help="a trajectory of the config: l-curves | square | s-curve (the "
                   "thesis's) | figure-eight | s-curve-fast | l-curves-exp (6.2's experiment) "
                   "(default l-curves)")
    p.add_argument("--controller", default="lqr", metavar="NAME",
                   help="lqr | klancar (default lqr)")
    p.add_argument("--feedback", default="agm", metavar="NAME",
                   help="odometry | gm | agm | truth | ekf: the pose the controller uses "
                   "(default agm: odometry + gyro/magnetometer yaw + accelerometer)")
    p.add_argument("--engine", default="core", metavar="NAME",
                   help="core (C core via cffi, default) | reference (float64 NumPy)")
    p.add_argument("--disturbance-set", metavar="NAME", default=None, dest="disturbance_set",
                   help="replace the kicks and the turn of [sim] by the config's "
                   "[sim.disturbance_sets.NAME] (pushes of several sizes, durations and profiles)")
    p.add_argument("--estimator", metavar="NAME", default=None,
                   help="the core's attitude estimator: "
                   f"{' | '.join(_estimator_names())} (default: the config's)")
    p.add_argument("--log", metavar="FILE.csv", default=None,
                   help="write the raw sensor stream fed to the core and the truth "
                   "(quaternion IMU -> nav NWU, position, yaw, movement) as CSV, see below")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--plot", metavar="DIR", default=None,
                   help="write the run's figures (yaw, accelerometer, XY, velocities, errors) "
                   "as PNG into DIR")
    _common(p)
    p.set_defaults(func=run_simulate)

    r = sub.add_parser(
        "report", help="all scenarios, controllers and feedbacks: figures and report.md",
        description="The main job: every thesis simulation through the C core, the figures "
        "of chapter 6, yaw baselines and a markdown report with the thesis's claims beside the "
        "results.", epilog=REPORT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("--out", metavar="DIR", default="build/report",
                   help="output folder (default build/report)")
    r.add_argument("--sweep", default="reduced", metavar="LEVEL",
                   help="sweep section (Fig. 4 Q-tuning, fixed vs scheduled LQR vs Klancar): "
                   "reduced (default, a few seeds) | full (20 seeds, larger grid) | none")
    _common(r)
    r.set_defaults(func=run_report)


def _estimator_names() -> tuple[str, ...]:
    from host.sim.runner import estimator_names

    return estimator_names()


def check_run_args(args):
    """The checks `simulate` and `pil` share: scenario, controller, feedback, seed, config and
    --plot folder. Returns (sim config, plot folder or None); UserError on a bad value."""
    from host.sim import config as C
    from host.sim import runner as R

    R.check_choice(args.controller, C.CONTROLLERS, "controller")
    R.check_choice(args.feedback, C.FEEDBACKS, "feedback")
    if args.seed is not None and args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    cfg = C.load(args.config)
    if getattr(args, "disturbance_set", None) is not None:
        from host.sim.disturbances import apply_disturbance_set
        cfg = apply_disturbance_set(cfg, args.disturbance_set)
    R.check_choice(args.scenario, C.scenario_names(cfg), "scenario")
    plot_dir = None
    if args.plot is not None:
        from host.tools.report import ensure_dir
        plot_dir = ensure_dir(args.plot, "--plot")
    return cfg, plot_dir


def run_simulate(args) -> int:
    from host.sim import metrics as M
    from host.sim import runner as R

    R.check_choice(args.engine, R.ENGINES, "engine")
    R.estimator_overrides(args.estimator)              # unknown name: one line, exit 2
    cfg, plot_dir = check_run_args(args)
    log_path = _check_log_path(args.log)

    def progress(frac: float) -> None:
        if not args.json:
            print(f"  {frac * 100:3.0f} %", file=sys.stderr, flush=True)

    res = R.simulate(cfg, args.scenario, args.controller, args.feedback, engine=args.engine,
                     seed=args.seed, estimator=args.estimator,
                     progress=progress if args.engine == "reference" else None)
    m = M.compute(res)
    if args.estimator is not None:
        m["estimator"] = args.estimator
    if log_path is not None:
        from host.sim import log as L
        m["log"] = str(L.write_log(res, log_path))
    if plot_dir is not None:
        from host.tools import plots
        m["plots"] = [str(p) for p in plots.run_figures(res, plot_dir)]
    if args.json:
        print(json.dumps(m))
        return 0
    print(f"{args.scenario}, {args.controller}, feedback {args.feedback}, engine {args.engine}, "
          f"seed {res.seed}: {m['duration_s']:.1f} s simulated in {res.wall_s:.3f} s")
    if cfg.sloped:
        print(f"  on a {math.degrees(cfg.slope_angle_rad):g} deg slope rising towards nav "
              f"{math.degrees(cfg.slope_direction_rad):g} deg (sim.slope)")
    if cfg.motor_field_on:
        k = cfg.motor_field_uT_per_rad_s
        print(f"  motor field (sim.motor_field), uT per rad/s: right {k[:, 0].tolist()}, "
              f"left {k[:, 1].tolist()}")
    print("\n".join(M.summary_lines(m)))
    for k in m["kicks"]:
        print(f"  kick at {k['t']:5.1f} s: true {k['true_m']:.3f} m, detected "
              f"{M.fmt(k['detected_m'])} m")
    a = m["angular_disturbance"]
    if a:
        print(f"  turn at {a['t']:5.1f} s ({a['true_rad']:.2f} rad): heading estimate error "
              f"after it {M.fmt(a['heading_estimate_error_after_rad'])} rad")
    for p in m.get("plots", []):
        print(f"  wrote {p}")
    if log_path is not None:
        print(f"  wrote {m['log']} ({len(res.t)} samples at {1.0 / cfg.imu_dt_s:g} Hz)")
    return 0


def _check_log_path(path):
    """--log FILE: its folder must exist (checked before the run, so no work is lost)."""
    if path is None:
        return None
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        raise UserError(f"--log {p}: is a folder, expected a file name such as run.csv")
    if not p.parent.is_dir():
        raise UserError(f"--log {p}: folder {p.parent} does not exist")
    return p


def run_report(args) -> int:
    from host.tools import report

    from host.tools import report_sweep

    if args.sweep not in report_sweep.LEVELS:
        raise UserError(f"--sweep must be one of {', '.join(report_sweep.LEVELS)}, "
                        f"got {args.sweep!r}")
    report.build(args.config, args.out, args.seed)
    report_sweep.append_to_report(args.config, args.out, args.sweep)
    return 0
