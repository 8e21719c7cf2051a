"""`python -m host report`: every scenario x controller x feedback through the C core, the
thesis figures, the yaw baselines and report.md with the metrics and the thesis's claims beside
what this simulation gives (chapter 6). Claims are checked, not tuned to.
"""
from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from host.tools import baselines
from host.tools import plots
from host.tools import report_pose
from host.console import Progress
from host.errors import UserError
from host.sim import config
from host.sim import metrics
from host.sim import runner

FIG_NUMBERS = {"l-curves": (22, 23, 24), "square": (25, 26, 27), "s-curve": (28, 29, 30)}
THESIS_FIG = {
    "l-curves": "LQR performs similarly to Klancar; the fused feedback with the accelerometer "
                "finishes close to the one without; the angular disturbance is rejected by all "
                "fused feedbacks; the kicks are rejected by the AGM feedback, but not entirely "
                "(information lost in the discriminator/ZVU); magnetometer noise is visible on "
                "the command but not too detrimental (Figs. 22-24).",
    "square": "All angular disturbances rejected with the fused models; linear disturbances "
              "rejected, though not entirely, with the accelerometer; Klancar slightly better "
              "than LQR, probably because of its higher e_y gain during the disturbance "
              "(Figs. 25-27).",
    "s-curve": "v_r = 0.1 m/s, w_r = +-0.1 rad/s for each half; the LQR keeps the gain designed "
               "for w_r = 0 (Figs. 28-30).",
}

#: The report's passages the README refers to, each emitted as <!-- claim:ID -->...<!-- /claim -->
#: (invisible when rendered). README.md marks its claims about the report with the same spans;
#: tests/test_readme_claims.py checks every README span has its report span and that the
#: README's numbers are the ones the report prints.
CLAIMS = {
    "runs": "the run count: every scenario x controller x feedback through the C core",
    "thesis-filters": "the chapter-6 runs use the thesis filters whatever [fusion] estimator says",
    "results-table": "the metrics table of every run",
    "fused-yaw": "fused yaw against gyro-only and magnetometer-only (Fig. 19)",
    "angular-disturbance": "the 0.5 rad turn is rejected only by the fused feedbacks",
    "kick-reading": "how much of each kick the AGM feedback pose registers",
    "kick-shortfall": "where the rest of the kick is lost (not the discriminator or the ZVU)",
    "lqr-klancar": "LQR against Klancar with AGM feedback",
    "kf-modes": "steady-state against recursive yaw KF (Fig. 40)",
    "odometry-vs-gm-square": "why odometry beats GM on the square",
    "beyond-thesis": "where the implementation goes beyond the thesis",
    "assumptions": "every assumption of the config (the pose-filter section lists them)",
    "evaluation": "the evaluate table, or which folder is missing",
    "sweeps": "the reduced sweep: Fig. 4 and fixed vs scheduled LQR vs Klancar",
}
CLAIM_SPAN = re.compile(r"<!-- claim:([a-z0-9-]+) -->(.*?)<!-- /claim -->", re.S)


def claim(cid: str, text: str, block: bool = False) -> str:
    """text marked as the report's passage for claim cid (a KeyError for an unknown id).
    block: text is whole Markdown blocks (a heading, a list, paragraphs) that start a line; the
    markers then stand on lines of their own, since a line that starts with ``<!--`` is an HTML
    block to a Markdown renderer and would show a heading or list item on it as plain text."""
    if cid not in CLAIMS:
        raise KeyError(f"unknown report claim {cid!r} (host/tools/report.py CLAIMS)")
    if block:
        return f"<!-- claim:{cid} -->\n{text.strip(chr(10))}\n<!-- /claim -->"
    return f"<!-- claim:{cid} -->{text}<!-- /claim -->"


def claim_spans(text: str) -> dict[str, str]:
    """{id: passage} of every claim span in a README or report text (one id may repeat: its
    passages are joined)."""
    out: dict[str, str] = {}
    for cid, body in CLAIM_SPAN.findall(text):
        out[cid] = out[cid] + "\n" + body if cid in out else body
    return out


def ensure_dir(path: str | Path, what: str) -> Path:
    """Creates a writable output folder or raises UserError (one line)."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UserError(f"{what} {p}: not writable ({exc.strerror or exc})") from None
    return p


def ideal_level_disp(res) -> np.ndarray:
    """The core's accelerometer KF + discriminator + ZVU (float64 reference) fed with the
    specific force de-rotated by the *true* tilt (zero unless sim.mount is set) and the true
    yaw: what the kicks would give if the tilt filter did not absorb them."""
    from host.core import params
    from host.reference.fusion import AccelAxis

    ps = params.load(res.cfg.path, trajectory=res.scenario)
    axes = [AccelAxis(ps.accel_model, ps.discriminator_m_s2, ps.zvu_buffer) for _ in range(2)]
    cal = baselines.calibrate(ps, res.imu)
    from host.sim.sensors import mount_matrix
    M_f = mount_matrix(res.cfg.mount_roll_rad, res.cfg.mount_pitch_rad)
    lv = cal[:, 3:6] @ M_f                      # sensor -> level body (M_f^T v)
    lv[:, 2] -= ps.gravity_m_s2
    yaw = res.truth[:, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    an = np.stack([c * lv[:, 0] - s * lv[:, 1], s * lv[:, 0] + c * lv[:, 1]], 1)
    out = np.zeros_like(an)
    for i in range(len(an)):
        out[i, 0] = axes[0].step(an[i, 0])
        out[i, 1] = axes[1].step(an[i, 1])
    return out


def push_alone_disp(res) -> np.ndarray:
    """The same accelerometer KF + discriminator + ZVU (float64 reference) fed only the kicks'
    own nav acceleration (host/sim/disturbances.accel) plus the run's accelerometer noise: no
    robot reaction, no tilt, no bias. What the discriminator and the ZVU alone keep of a push."""
    from host.core import params
    from host.reference.fusion import AccelAxis
    from host.sim import disturbances

    ps = params.load(res.cfg.path, trajectory=res.scenario)
    t = np.arange(len(res.t)) * res.cfg.imu_dt_s
    a = np.zeros((len(t), 2))
    for k in res.cfg.kicks:
        a += disturbances.accel(k, t)
    rng = np.random.default_rng(res.seed)
    a = a + res.cfg.accel_noise_std_m_s2 * rng.standard_normal(a.shape)
    axes = [AccelAxis(ps.accel_model, ps.discriminator_m_s2, ps.zvu_buffer) for _ in range(2)]
    out = np.zeros_like(a)
    for i in range(len(a)):
        out[i, 0] = axes[0].step(a[i, 0])
        out[i, 1] = axes[1].step(a[i, 1])
    return out


def kick_detection(res, disp: np.ndarray) -> list[float]:
    dt = res.cfg.imu_dt_s
    out = []
    for p in res.cfg.kicks:
        i0 = int(math.floor(p.t_s / dt))
        i1 = min(len(disp) - 1, int(math.ceil((p.t_s + p.duration_s + res.cfg.kick_settle_s) / dt)))
        u = p.amount / np.linalg.norm(p.amount)
        out.append(float((disp[i1] - disp[i0]) @ u))
    return out


#: the disturbance decomposition of "why odometry beats GM on the square": the thesis set, each
#: half of it alone, and nothing
DECOMPOSITION = ("thesis", "turn only", "kicks only", "none")


def _track_error(res) -> np.ndarray:
    """True minus reference position (m, nav x, y) at the control ticks."""
    ctl = np.flatnonzero(res.rec["control_ran"] != 0)
    return res.truth[ctl, :2] - res.rec["pose_ref"][ctl, :2]


def decomposition(cfg, runs: dict, engine: str, seed: int) -> dict:
    """Odometry and GM feedback (LQR) on every scenario with the thesis disturbances, the turn
    alone, the kicks alone and none: which disturbance each feedback misses, and how the errors
    the unseen turn and the unseen kicks cause add up (as vectors, so they can cancel)."""
    import dataclasses

    variants = {"thesis": cfg, "turn only": dataclasses.replace(cfg, kicks=()),
                "kicks only": dataclasses.replace(cfg, turn=None),
                "none": dataclasses.replace(cfg, kicks=(), turn=None)}
    out = {}
    for sc in config.SCENARIOS:
        row = {}
        for fb in ("odometry", "gm"):
            err, d = {}, {}
            for name, c in variants.items():
                res = runs[(sc, "lqr", fb)] if name == "thesis" else runner.simulate(
                    c, sc, "lqr", fb, engine=engine, seed=seed,
                    app_overrides=THESIS_FILTERS)
                m = metrics.compute(res)
                err[name] = _track_error(res)
                d[name] = {"rms_m": m["rms_tracking_error_m"], "final_m": m["final_error_m"],
                           "yaw_rmse_rad": m["yaw_rmse_rad"],
                           "final_vec_m": [float(v) for v in err[name][-1]]}
            # the part each disturbance adds on its own (the undisturbed run's error removed)
            et = err["turn only"] - err["none"]
            ek = err["kicks only"] - err["none"]
            both = err["thesis"] - err["none"]
            dot = np.sum(et * ek, axis=1)
            d["interaction"] = {
                "mean_dot_m2": float(np.mean(dot)),
                "cos": float(np.mean(dot) / math.sqrt(np.mean(np.sum(et * et, 1))
                                                      * np.mean(np.sum(ek * ek, 1)))),
                "rms_sum_of_parts_m": float(np.sqrt(np.mean(np.sum((et + ek) ** 2, 1)))),
                "rms_both_m": float(np.sqrt(np.mean(np.sum(both ** 2, 1)))),
            }
            row[fb] = d
        # how far the reference goes from where it was when the turn happened
        res = runs[(sc, "lqr", "odometry")]
        ref = res.rec["pose_ref"][:, :2]
        if cfg.turn is not None:
            i0 = min(len(ref) - 1, int(round(cfg.turn.t_s / cfg.imu_dt_s)))
            row["odometry"]["reach_m"] = float(np.max(np.hypot(*(ref[i0:] - ref[i0]).T)))
        else:
            row["odometry"]["reach_m"] = 0.0
        out[sc] = row
    return out


def _f(x, nd=3) -> str:
    if x is None:
        return "null"
    if isinstance(x, float) and not math.isfinite(x):
        return "nan"
    return f"{x:.{nd}f}"


ROOT = Path(__file__).resolve().parents[2]
# `make evaluate` (python -m host evaluate DATA --out ...) writes it; the report only reads it,
# so `make` stays as fast as before and builds without the recordings.
EVALUATION = ROOT / "build" / "evaluate" / "evaluate.json"


def eval_data_dir() -> Path:
    """The development recordings: $NWMR_EVAL_DATA, else ../shared/data/broad-dev beside the
    repository (the Makefile's EVAL_DATA default)."""
    import os

    env = os.environ.get("NWMR_EVAL_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data" / "broad-dev"


def _shown(p: Path) -> str:
    """A path as the report prints it: from the repository's root when inside it (the report
    is published in docs/results.md, where a machine's absolute path means nothing)."""
    try:
        return str(Path(p).resolve().relative_to(ROOT))
    except ValueError:
        return str(p)


def evaluation_md(path: Path | None = None) -> list[str]:
    """The report's section on real recordings: the cached `evaluate` table, or why there is
    none (no results yet, and whether the data folder is there)."""
    from host.tools.evaluate import table_lines

    path = EVALUATION if path is None else Path(path)
    L = ["## Attitude on real recordings (evaluate)\n"]
    data = eval_data_dir()
    if not path.is_file():
        if data.is_dir():
            why = (f"the recordings are in `{data}` but `make evaluate` has not been run "
                   f"(no `{path.name}` in `{_shown(path.parent)}`)")
        else:
            why = (f"the data folder `{data}` is missing (the recordings are not in the "
                   "repository; set EVAL_DATA / NWMR_EVAL_DATA to their folder)")
        L.append(f"Not evaluated in this build: {why}. `make evaluate` runs every estimator and "
                 "baseline on them (a few minutes) and the next `make report` shows the table.\n")
        return L
    try:
        res = json.loads(path.read_text())
        table = table_lines(res, markdown=True)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        L.append(f"The evaluation results `{_shown(path)}` could not be read ({exc}).\n")
        return L
    from host.core.build import source_hash

    stale = res.get("core_source_hash") != source_hash()
    L.append(f"RMS orientation error in degrees, total / heading / inclination, of every "
             f"estimator and baseline on the logs in {', '.join(f'`{f}`' for f in res['folders'])} "
             f"({len(res['trials'])} logs; `python -m host evaluate`, {res['wall_s']:g} s). "
             f"Scoring: {res['scoring']}. Frames: {res['frames']}. Baseline settings: "
             + ", ".join(f"{m} " + (v if isinstance(v, str) else
                                   " ".join(f"{k} {x:g}" for k, x in v.items()))
                         for m, v in res["settings"].items())
             + ".\n")
    if stale:
        L.append("**These results are from another build of the C core** (source hash "
                 f"{res.get('core_source_hash')}): rerun `make evaluate`.\n")
    L += table + [""]
    return L


def build(config_path=None, out_dir: str | Path = "build/report", seed: int | None = None,
          engine: str = "core", stream=sys.stderr, evaluation: Path | None = None,
          quick: bool = False) -> dict:
    """Every chapter-6 run, the figures, DIR/metrics.json and DIR/report.md rendered from it.
    quick: the same runs and text without drawing the figures and without the third-party
    yaw baselines (their rows are left out): every claim of the report in a few seconds, for
    tests/test_readme_claims.py."""
    cfg = config.load(config_path)
    out = ensure_dir(out_dir, "--out")
    seed = cfg.seed if seed is None else seed
    if seed < 0:
        raise UserError(f"--seed must be >= 0, got {seed}")
    combos = [(s, c, f) for s in config.SCENARIOS for c in config.CONTROLLERS for f in config.FEEDBACKS]
    prog = Progress(len(combos) + 1 + len(config.SCENARIOS) + 1, "report", "steps", every_s=0,
                    stream=stream)
    runs, mets = _chapter6_runs(cfg, combos, engine, seed, prog)
    recursive = runner.simulate(cfg, *MAIN_RUN, engine=engine, seed=seed,
                           app_overrides={"yaw_mode": "recursive", **THESIS_FILTERS})
    rec_m = metrics.compute(recursive)
    prog.advance(note="l-curves lqr agm (recursive yaw KF)")
    base = _baselines(cfg, runs, quick, prog)
    decomp = decomposition(cfg, runs, engine, seed)
    ideal = {sc: ideal_level_disp(runs[(sc, "lqr", "agm")]) for sc in config.SCENARIOS}
    alone = {sc: push_alone_disp(runs[(sc, "lqr", "agm")]) for sc in config.SCENARIOS}
    figs = _figures(runs, recursive, ideal["l-curves"], out, quick)
    prog.advance(note="figures" + (" (quick: not drawn)" if quick else ""))
    summary = {
        "config": str(cfg.path), "config_sha256": cfg.base.sha256, "seed": seed,
        "engine": engine,
        "runs": [mets[k] for k in combos],
        "recursive_yaw_kf": rec_m,
        "baselines_yaw": base,
        # library baselines whose optional package is not installed (one line in report.md)
        "baselines_left_out": [] if quick else baselines.missing_library_rows(),
        "ideal_level_kicks_m": {sc: kick_detection(runs[(sc, "lqr", "agm")], ideal[sc])
                                for sc in config.SCENARIOS},
        "push_alone_kicks_m": {sc: kick_detection(runs[(sc, "lqr", "agm")], alone[sc])
                               for sc in config.SCENARIOS},
        "odometry_vs_gm": decomp,
        "estimator": THESIS_FILTERS["estimator"],
        "config_estimator": str(cfg.base.tables.get("fusion", {}).get("estimator", "?")),
        "quick": quick,
        "kf_modes": _kf_modes(cfg, runs[MAIN_RUN], recursive, mets[MAIN_RUN], rec_m),
        "setup": _setup(cfg, seed, figs),
        "wall_s": round(prog.elapsed_s, 2),
    }
    (out / "metrics.json").write_text(json.dumps(summary, indent=1))
    # the text from the JSON alone (what `render_md` of a metrics.json file gives too)
    md = (render_md(json.loads((out / "metrics.json").read_text())) + "\n"
          + claim("evaluation", "\n".join(evaluation_md(evaluation)), block=True) + "\n")
    (out / "report.md").write_text(md)
    print(f"report: {out / 'report.md'} ({len(figs)} figures, {summary['wall_s']:.1f} s)",
          file=stream)
    return summary


#: the run the figures 19-21 and 40 and the recursive-KF comparison are of
MAIN_RUN = ("l-curves", "lqr", "agm")
#: the chapter-6 reproduction runs the thesis filters and the thesis's feedforward (2.9)/(2.10)
#: whatever [fusion] estimator and control.feedforward say (the issue-24 section shows both)
THESIS_FILTERS = {"estimator": "thesis", "feedforward": "thesis"}


def _chapter6_runs(cfg, combos, engine: str, seed: int, prog) -> tuple[dict, dict]:
    """{(scenario, controller, feedback): SimResult} and {same: metrics} of every combination."""
    runs: dict[tuple[str, str, str], runner.SimResult] = {}
    mets: dict[tuple[str, str, str], dict] = {}
    for key in combos:
        res = runner.simulate(cfg, *key, engine=engine, seed=seed, app_overrides=THESIS_FILTERS)
        runs[key] = res
        mets[key] = m = metrics.compute(res)
        prog.advance(note=" ".join(key) + (": diverged" if m["diverged"] else
                     f": rms {m['rms_tracking_error_m']:.3f} m, "
                     f"{m['realtime_factor']:.0f}x real time"))
    return runs, mets


def _baselines(cfg, runs: dict, quick: bool, prog) -> dict:
    """The yaw baselines on each scenario's LQR/AGM stream (quick: the libraries left out)."""
    from host.core import params

    base = {}
    for sc in config.SCENARIOS:
        res = runs[(sc, "lqr", "agm")]
        cal = baselines.calibrate(params.load(cfg.path, trajectory=sc), res.imu)
        base[sc] = baselines.yaw_table(cal, cfg.imu_dt_s, res.truth[:, 2], res.rec["yaw_rad"],
                                yaw0_rad=float(res.truth[0, 2]), libraries=not quick)
        prog.advance(note=f"baselines {sc}")
    return base


def _figures(runs: dict, recursive, ideal_l_curves, out: Path, quick: bool) -> dict[str, Path]:
    """Draws the figures (quick: only their file names, nothing drawn)."""
    def draw(fn, *a):
        return a[-1] if quick else fn(*a)

    main = runs[MAIN_RUN]
    figs: dict[str, Path] = {"fig19": draw(plots.fig_yaw, main, out / "fig19_yaw_l-curves.png")}
    figs["fig20_21"] = draw(lambda r, p: plots.fig_accel(r, p, ideal_l_curves), main,
                            out / "fig20_21_accel_l-curves.png")
    for sc, (fxy, fv, fe) in FIG_NUMBERS.items():
        by_fb = {fb: runs[(sc, "lqr", fb)] for fb in config.FEEDBACKS}
        figs[f"fig{fxy}"] = draw(plots.fig_xy, by_fb, out / f"fig{fxy}_xy_{sc}.png")
        figs[f"fig{fxy}k"] = draw(plots.fig_xy, {fb: runs[(sc, "klancar", fb)]
                                                 for fb in config.FEEDBACKS},
                                  out / f"fig{fxy}_xy_{sc}_klancar.png")
        figs[f"fig{fv}"] = draw(plots.fig_velocities, runs[(sc, "lqr", "agm")],
                                out / f"fig{fv}_velocities_{sc}.png")
        figs[f"fig{fe}"] = draw(plots.fig_errors, runs[(sc, "lqr", "agm")],
                                out / f"fig{fe}_errors_{sc}.png")
    figs["fig40"] = draw(plots.fig_kf_modes, main, recursive, out / "fig40_kf_modes.png")
    return figs


def _kf_modes(cfg, steady, recursive, steady_m: dict, recursive_m: dict) -> dict:
    """Steady-state against recursive yaw KF on the same run (Fig. 40)."""
    diff = metrics.wrap(recursive.rec["yaw_rad"].astype(float) - steady.rec["yaw_rad"])
    return {"max_abs_yaw_diff_rad": float(np.max(np.abs(diff))),
            "max_abs_yaw_diff_after_2s_rad": float(np.max(np.abs(
                diff[int(round(2.0 / cfg.imu_dt_s)):]))),
            "steady_yaw_rmse_rad": steady_m["yaw_rmse_by_source_rad"]["fused"],
            "recursive_yaw_rmse_rad": recursive_m["yaw_rmse_by_source_rad"]["fused"]}


def _setup(cfg, seed: int, figs: dict[str, Path]) -> dict:
    """What the text states of the config and the design, so report.md renders from
    metrics.json alone: the simulated sensors and disturbances, the tilt gate, the e_y gains,
    the figures' file names and the pose-filter section (its own runs)."""
    kicks = [{"amount": [float(x) for x in k.amount], "t_s": k.t_s, "duration_s": k.duration_s,
              "profile": k.profile, "size_m": float(np.linalg.norm(k.amount))}
             for k in cfg.kicks]
    turn = (None if cfg.turn is None else
            {"amount": [float(x) for x in cfg.turn.amount], "t_s": cfg.turn.t_s,
             "duration_s": cfg.turn.duration_s})
    tk = cfg.base.tilt_kf
    lqr_k_y, klancar_k_y = _gains(cfg)
    return {
        "config_name": cfg.path.name,
        "scenarios": list(config.SCENARIOS), "controllers": list(config.CONTROLLERS),
        "feedbacks": list(config.FEEDBACKS),
        "sim": {"gyro_bias_rad_s": [float(x) for x in cfg.gyro_bias_rad_s],
                "gyro_bias_walk": cfg.gyro_bias_walk,
                "gyro_noise_std_rad_s": cfg.gyro_noise_std_rad_s,
                "accel_bias_m_s2": [float(x) for x in cfg.accel_bias_m_s2],
                "accel_noise_std_m_s2": cfg.accel_noise_std_m_s2,
                "mag_yaw_noise_var_rad2": cfg.mag_yaw_noise_var_rad2,
                "yaw_kf_r": cfg.base.yaw_kf.r, "wheel_tau_s": cfg.wheel_tau_s,
                "counts_per_rev": cfg.counts_per_rev, "turn": turn, "kicks": kicks,
                "kick_peak_accel_m_s2": (metrics.dist.peak_accel(cfg.kicks[0]) if cfg.kicks
                                         else None),
                "kick_settle_s": cfg.kick_settle_s},
        "tilt_kf": {"accel_reject_m_s2": tk.accel_reject_m_s2,
                    "accel_recovery_s": tk.accel_recovery_s},
        "gains": {"lqr_k_y": lqr_k_y, "klancar_k_y": klancar_k_y},
        "figures": {k: Path(v).name for k, v in figs.items()},
        "pose_section": report_pose.section(cfg.path, seeds=(seed,)),
    }


def _gains(cfg) -> tuple[float, float]:
    """e_y gains: LQR's K[1][1] (w per m of e_y) and Klancar's K_y at the LQR operating point."""
    from codegen.design import build_design
    d = build_design(cfg.base)
    return float(d.lqr.K[1][1]), float(d.klancar_at_lqr_point.k_y)


# ------------------------------------------------------------------------------------ markdown
TEMPLATES = Path(__file__).resolve().parent / "templates"


def _environment():
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES),
                             undefined=jinja2.StrictUndefined, trim_blocks=True,
                             lstrip_blocks=True, keep_trailing_newline=False,
                             autoescape=False)
    env.filters.update(
        f=_f, fmt=format, para=lambda text: re.sub(r"\s*\n\s*", " ", text.strip()),
        items=lambda text: re.sub(r"\n +", " ", text),
        vec=lambda v: "[" + ", ".join(f"{x:g}" for x in v) + "]",
        claim=lambda text, cid, block=False: claim(cid, text, block))
    return env


def render_md(summary: dict) -> str:
    """The chapter-6 part of report.md from a metrics.json (templates/report.md.j2)."""
    mets: dict = {}
    for r in summary["runs"]:
        mets.setdefault(r["scenario"], {}).setdefault(r["controller"], {})[r["feedback"]] = r
    setup = summary["setup"]
    return _environment().get_template("report.md.j2").render(
        s=summary, setup=setup, sim=setup["sim"], mets=mets, scenarios=setup["scenarios"],
        controllers=setup["controllers"], feedbacks=setup["feedbacks"],
        claim_rows=[(cid, " | ".join(row)) for cid, *row in _claims(summary, mets)],
        decomposition=DECOMPOSITION, dec=summary["odometry_vs_gm"],
        square=_square_facts(summary["odometry_vs_gm"]), fig_numbers=FIG_NUMBERS,
        thesis_fig=THESIS_FIG, main=mets["l-curves"]["lqr"]["agm"],
        baseline_names=list(next(iter(summary["baselines_yaw"].values())).keys()),
        install_baselines=baselines.INSTALL_BASELINES,
        per_scenario_m=lambda d: "; ".join(f"{sc}: " + ", ".join(f"{x:.3f}" for x in v) + " m"
                                           for sc, v in d.items()),
        lst=lambda v, spec: ", ".join(format(x, spec) for x in v))


def _square_facts(dec: dict) -> dict:
    """What "why odometry beats GM on the square" concludes, from the decomposition runs."""
    o, g = dec["square"]["odometry"], dec["square"]["gm"]
    return {"beats": o["thesis"]["rms_m"] < g["thesis"]["rms_m"],
            "cancel": (o["thesis"]["rms_m"] < min(o["turn only"]["rms_m"],
                                                  o["kicks only"]["rms_m"])
                       and o["interaction"]["mean_dot_m2"] < 0.0),
            "others": [sc for sc in dec if sc != "square"],
            "reach": {sc: dec[sc]["odometry"]["reach_m"] for sc in dec}}


def _claims(summary: dict, mets: dict) -> list[tuple[str, str, str, str, str]]:
    """(id, claim, thesis, here, verdict) rows (id: CLAIMS, "" for a row the README does not
    cite); verdicts from explicit, stated thresholds. A row whose runs diverged is left out."""
    rows = [row(summary, mets) for row in CLAIM_ROWS]
    return [r for r in rows if r is not None]


def _claim_fused_yaw(summary, mets):
    ys = mets["l-curves"]["lqr"]["agm"]["yaw_rmse_by_source_rad"]
    gyro_final = summary["baselines_yaw"]["l-curves"]["gyro only (5.17)"]["final_abs_rad"]
    if None in ys.values():
        return None
    ok = ys["fused"] < 0.5 * ys["mag"] and ys["fused"] < gyro_final
    return ("fused-yaw", "Fused yaw stays close to the truth; gyro-only drifts; "
            "magnetometer-only is noisy (Fig. 19)",
            "KF very close to the real yaw; gyro drifting by the end; magnetometer noisy, "
            "drift-less",
            f"RMSE fused {ys['fused']:.3f} rad, magnetometer {ys['mag']:.3f} rad; "
            f"gyro-only final error {gyro_final:.3f} rad (RMSE {ys['gyro']:.3f})",
            "holds" if ok else "does not hold (fused RMSE not < half the magnetometer's "
            "or not < gyro drift)")


def _claim_angular_disturbance(summary, mets):
    errs = {}
    for fb in ("odometry", "gm", "agm"):
        a = mets["l-curves"]["lqr"][fb]["angular_disturbance"]
        errs[fb] = None if a is None else a["heading_estimate_error_after_rad"]
    if None in errs.values():
        return None
    ok = errs["odometry"] > 0.3 and errs["gm"] < 0.1 and errs["agm"] < 0.1
    return ("angular-disturbance",
            "The 0.5 rad angular disturbance is rejected only by the fused feedbacks",
            "odometry cannot cope; all fused controllers reject it",
            "mean heading-estimate error 2-7 s after it: odometry "
            f"{errs['odometry']:.3f}, GM {errs['gm']:.3f}, AGM {errs['agm']:.3f} rad "
            "(l-curves, LQR)",
            "holds" if ok else "does not hold (threshold: odometry > 0.3, fused < 0.1)")


def _kicks_detected(mets) -> list | None:
    det = [k["detected_m"] for k in mets["l-curves"]["lqr"]["agm"]["kicks"]]
    return det if det and None not in det else None


def _claim_kick_reading(summary, mets):
    det = _kicks_detected(mets)
    if det is None:
        return None
    # +-10 % of the thesis's 0.39 m: a wrong result misses it (0.3-0.5 m could not fail)
    ok = all(abs(d - 0.39) <= 0.039 for d in det)
    return ("kick-reading", "Each 0.5 m kick is detected as about 0.39 m (d = 0.5 m/s^2, N = 5)",
            "about 0.39 m for both kicks",
            "AGM feedback pose registered (kicks[].detected_m): "
            + ", ".join(f"{d:.3f}" for d in det) + " m",
            "holds (within 10 % of 0.39 m)" if ok else
            "does not hold (not within 10 % of 0.39 m)")


def _claim_kick_shortfall(summary, mets):
    if _kicks_detected(mets) is None:
        return None
    ideal = summary["ideal_level_kicks_m"]["l-curves"]
    alone = summary["push_alone_kicks_m"]["l-curves"]
    size = [k["size_m"] for k in summary["setup"]["sim"]["kicks"]]
    keep = min(a / n for a, n in zip(alone, size))
    return ("kick-shortfall", "The kick shortfall is lost in the discriminator and the ZVU",
            "information loss of the modified KF",
            "the same KF + discriminator + ZVU fed the push's own acceleration alone "
            "(with the accelerometer noise; no robot reaction, no tilt): "
            + ", ".join(f"{d:.3f}" for d in alone) + " m; fed the run's accelerometer "
            "de-rotated by the true tilt (the robot reacting): "
            + ", ".join(f"{d:.3f}" for d in ideal) + " m",
            f"does not hold: they keep {100 * keep:.0f} % or more of the push; the loss "
            "is the robot's own recovery motion, integrated by the accelerometer and "
            "counted by the odometry as well (double counting)" if keep >= 0.9 else
            "holds (the discriminator/ZVU lose over 10 % of the push)")


def _claim_kicks_partly_rejected(summary, mets):
    fg = mets["l-curves"]["lqr"]["gm"]["final_error_m"]
    fa = mets["l-curves"]["lqr"]["agm"]["final_error_m"]
    if fg is None or fa is None:
        return None
    return ("", "The kicks are partly rejected by the AGM feedback", "rejected, but not entirely",
            f"final error AGM {fa:.3f} m vs GM {fg:.3f} m (l-curves, LQR)",
            "holds" if fa < fg - 0.05 else "does not hold (AGM not at least 5 cm "
            "better than GM at the end)")


def _claim_lqr_klancar(summary, mets):
    cmp, diffs, ok_all = [], [], True
    for sc in summary["setup"]["scenarios"]:
        lq = mets[sc]["lqr"]["agm"]["rms_tracking_error_m"]
        kl = mets[sc]["klancar"]["agm"]["rms_tracking_error_m"]
        if lq is None or kl is None:
            ok_all = False
            continue
        cmp.append(f"{sc}: LQR {lq:.3f} / Klancar {kl:.3f} m")
        diffs.append((abs(lq - kl), abs(lq - kl) / max(lq, kl), kl < lq))
        ok_all &= abs(lq - kl) <= 0.25 * max(lq, kl)
    most = max(diffs) if diffs else (math.nan, math.nan, False)
    return ("lqr-klancar", "LQR performs close to Klancar", "similar performance",
            "RMS tracking error, AGM feedback: " + "; ".join(cmp) + f"; largest difference "
            f"{most[0]:.3f} m ({100 * most[1]:.0f} % of the larger); Klancar lower on "
            f"{sum(d[2] for d in diffs)} of {len(diffs)}",
            "holds" if ok_all else "does not hold (threshold: within 25 %)")


def _claim_klancar_on_the_square(summary, mets):
    lq = mets["square"]["lqr"]["agm"]["rms_tracking_error_m"]
    kl = mets["square"]["klancar"]["agm"]["rms_tracking_error_m"]
    if lq is None or kl is None:
        return None
    gains = summary["setup"]["gains"]
    return ("", "Klancar slightly better than LQR on the square (thesis: its higher e_y "
            "gain)", "slightly better",
            f"RMS LQR {lq:.3f} m, Klancar {kl:.3f} m; not a higher e_y gain: Klancar's "
            f"K_y {gains['klancar_k_y']:.2f} is below LQR's {gains['lqr_k_y']:.2f}: its lower "
            "gains react less to the AGM feedback's double-counted kick",
            ("holds" if kl < lq - 0.005 else
             "within 5 mm: no measurable difference" if abs(kl - lq) <= 0.005 else
             "does not hold"))


def _claim_kf_modes(summary, mets):
    km = summary["kf_modes"]
    return ("kf-modes",
            "Steady-state and recursive yaw KFs give nearly the same estimate (Fig. 40)",
            "very similar estimations",
            f"max abs difference after the first 2 s {km['max_abs_yaw_diff_after_2s_rad']:.4f} "
            f"rad ({km['max_abs_yaw_diff_rad']:.3f} rad at the start, while the recursive "
            f"filter's P0 makes it trust the first noisy magnetometer samples); RMSE steady "
            f"{_f(km['steady_yaw_rmse_rad'], 4)}, recursive "
            f"{_f(km['recursive_yaw_rmse_rad'], 4)} rad",
            "holds" if km["max_abs_yaw_diff_after_2s_rad"] < 0.05 else
            "does not hold (> 0.05 rad after 2 s)")


#: the rows of "Thesis claims against this simulation", in order
CLAIM_ROWS = (_claim_fused_yaw, _claim_angular_disturbance, _claim_kick_reading,
              _claim_kick_shortfall, _claim_kicks_partly_rejected, _claim_lqr_klancar,
              _claim_klancar_on_the_square, _claim_kf_modes)


# ------------------------------------------------------------------------ docs/results.md
#: the generated documents in docs/ (rendered by the programs; the claims test reads the rest)
GENERATED_DOCS = ("results.md", "performance.md", "config.md")
IMAGE = re.compile(r"!\[([^\]]*)\]\(([^):]+\.png)\)")


def machine() -> str:
    """'HOST: CPU MODEL, N cores, load average L' of this machine (what a figure was measured
    on)."""
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")),
                       cpu)
    except OSError:
        pass
    load = f", load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    return f"{platform.node() or '?'}: {cpu}, {os.cpu_count() or '?'} cores{load}"


def publish(report_md: Path, dest: Path, command: str, when=None) -> Path:
    """docs/results.md: DIR/report.md (every section as the report wrote it) under a header
    with the command, the machine and the date; figure links point into the report folder
    (figures are drawn by the report, not committed)."""
    import datetime
    import os

    report_md, dest = Path(report_md), Path(dest)
    when = when or datetime.datetime.now(datetime.timezone.utc)
    figs = Path(os.path.relpath(report_md.parent.resolve(), dest.parent.resolve()))
    body = IMAGE.sub(lambda m: f"![{m.group(1)}]({(figs / m.group(2)).as_posix()})",
                     report_md.read_text())
    summary = json.loads((report_md.parent / "metrics.json").read_text())
    head = _environment().get_template("results_header.md.j2").render(
        command=command, machine=machine(), when=when.strftime("%Y-%m-%d %H:%M UTC"),
        config=Path(summary["config"]).name, sha=summary["config_sha256"][:16],
        seed=summary["seed"], figures=figs.as_posix())
    ensure_dir(dest.parent, "--results")
    dest.write_text(head.rstrip("\n") + "\n\n" + body)
    return dest
