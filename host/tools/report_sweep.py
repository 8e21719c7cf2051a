"""The sweep section of the report (`python -m host report --sweep reduced|full|none`):
the thesis's Fig. 4 (Q-tuning on the square: tracking error against control effort over
alpha_x, alpha_y) with its Pareto front and robustness map, and fixed LQR vs the two scheduled
LQR designs vs Klancar on trajectories whose speed and curvature vary (disturbed and, on the
fast ones, undisturbed), with the scheduled gains and a verdict computed from the runs. Every
number comes from `python -m host sweep` runs (host/tools/sweep.py) under DIR/sweeps/, so the
tables there are the report's sources. "reduced" (make's default) is a few seeds on a small
grid; "full" the larger grid with 20 seeds.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

LEVELS = ("none", "reduced", "full")

FIG4 = {"reduced": (["lqr.q_diag[1]=10,50,200", "lqr.q_diag[0]=0.5,1,4"], "1-2"),
        "full": (["lqr.q_diag[1]=5,10,25,50,100,200", "lqr.q_diag[0]=0.25,0.5,1,2,4"], "1-20")}
SCHED_SCENARIOS = ("figure-eight", "s-curve-fast", "s-curve", "l-curves")
FAST = ("figure-eight", "s-curve-fast")          # "better on the fast trajectories"
SCHED_FEEDBACKS = ("truth", "agm")
SCHED_SEEDS = {"reduced": "1-2", "full": "1-20"}
# label, controller, grid (one setting each); the scheduled variants differ in lqr.schedule_w
VARIANTS = (("fixed LQR", "lqr", []),
            ("scheduled LQR (v_r)", "lqr", ["lqr.schedule=true", "lqr.schedule_w=false"]),
            ("scheduled LQR (v_r, w_r)", "lqr", ["lqr.schedule=true", "lqr.schedule_w=true"]),
            ("Klancar", "klancar", []))
SCHEDULED = ("scheduled LQR (v_r)", "scheduled LQR (v_r, w_r)")
# every [sim] disturbance on every scenario; none on the fast ones, which isolates the tracking
CONDITIONS = (("disturbed", [], SCHED_SCENARIOS),
              ("undisturbed", ["sim.kicks.enabled=false", "sim.angular_disturbance.enabled=false"],
               FAST))
SAME_PCT = 1.0          # paired median change within +-1 %: "no different"


def _run(config, out: Path, scenario, controller, feedback, grid, seeds, workers, stream):
    from host.tools import sweep as S

    import shutil

    sw = S.build(config, scenario, controller, feedback, grid, [], None, 0, seeds)
    shutil.rmtree(out, ignore_errors=True)          # the report always runs its sweeps afresh
    S.execute(sw, out, workers=workers, quiet=True)
    return S.read_table(out)


def _stat(table, setting: int | None = None) -> dict:
    d = table.to_pydict()
    sel = [i for i, s in enumerate(d["setting"]) if setting is None or s == setting]
    x = np.array([d["rms_tracking_error_m"][i] for i in sel
                  if d["rms_tracking_error_m"][i] is not None], float)
    eff = np.array([d["control_effort_rad_s"][i] for i in sel
                    if d["control_effort_rad_s"][i] is not None], float)
    sat = np.array([d["saturated_fraction"][i] for i in sel
                    if d["saturated_fraction"][i] is not None], float)
    div = sum(1 for i in sel if d["status"][i] != "ok")
    return {"n": len(sel), "bad": div,
            "median": float(np.median(x)) if len(x) else None,
            "p95": float(np.percentile(x, 95)) if len(x) else None,
            "worst": float(np.max(x)) if len(x) else None,
            "effort": float(np.median(eff)) if len(eff) else None,
            "saturated": float(np.median(sat)) if len(sat) else None,
            "by_seed": {d["seed"][i]: d["rms_tracking_error_m"][i] for i in sel}}


def paired(a: dict, b: dict) -> dict | None:
    """b against a on the same seeds: relative change of the RMS error per seed, %, its median
    and worst, and how many seeds b is worse by more than SAME_PCT (None: no common seed where
    both ran)."""
    rel = [100.0 * (b["by_seed"][s] / a["by_seed"][s] - 1.0) for s in a["by_seed"]
           if a["by_seed"][s] and b["by_seed"].get(s) is not None]
    if not rel:
        return None
    rel = np.array(rel)
    return {"median_pct": float(np.median(rel)), "worst_pct": float(np.max(rel)),
            "best_pct": float(np.min(rel)), "n_worse": int(np.sum(rel > SAME_PCT)),
            "n": len(rel)}


def verdict_word(pct: float) -> str:
    return ("better than" if pct < -SAME_PCT else "worse than" if pct > SAME_PCT
            else f"no different (within {SAME_PCT:g} %) from")


def _f(v, nd=4) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def schedule_figure(results: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(cond, fb, scs) for cond, _, scs in CONDITIONS for fb in SCHED_FEEDBACKS]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4), squeeze=False)
    width = 0.8 / len(VARIANTS)
    for ax, (cond, fb, scs) in zip(axes[0], panels):
        for k, (label, _, _) in enumerate(VARIANTS):
            med = np.array([results[(cond, sc, fb, label)]["median"] or np.nan for sc in scs])
            p95 = np.array([results[(cond, sc, fb, label)]["p95"] or np.nan for sc in scs])
            xs = np.arange(len(scs)) + (k - (len(VARIANTS) - 1) / 2) * width
            ax.bar(xs, med, width, label=label)
            ax.errorbar(xs, med, yerr=[np.zeros(len(med)), p95 - med], fmt="none", ecolor="k",
                        capsize=2, lw=0.8)
        ax.set_xticks(np.arange(len(scs)), scs, fontsize=8)
        ax.set_ylabel("RMS tracking error (m): median, bar to p95")
        ax.set_title(f"{cond}, feedback {fb}", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Fixed vs scheduled LQR vs Klancar over seeds", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def gain_figure(config, path: Path) -> Path:
    """The scheduled gains over the grid, both designs, beside the fixed gain: K_vy (speed on
    lateral error), K_wy and K_wphi (turn rate on lateral and heading error) against w_r, one
    line per v_r of the grid."""
    import dataclasses

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from codegen import lqr
    from codegen.config import load_config

    cfg = load_config(config)
    fixed = lqr.design_from_config(cfg.lqr, cfg.rates.control_dt_s).K
    tabs = {}
    for over_w in (False, True):
        c = dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, schedule_w=over_w))
        tabs[over_w] = lqr.schedule_from_config(c)
    entries = (((0, 1), "K_vy (m/s per m)"), ((1, 1), "K_wy (rad/s per m)"),
               ((1, 2), "K_wphi (rad/s per rad)"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    cmap = plt.get_cmap("viridis")
    for ax, ((r, c), name) in zip(axes, entries):
        for over_w, ls in ((False, "-"), (True, "--")):
            t = tabs[over_w]
            for i, v in enumerate(t.v_m_s):
                ax.plot(t.w_rad_s, t.K[i, :, r, c], ls, color=cmap(i / max(1, len(t.v_m_s) - 1)),
                        lw=1.2, label=f"v_r {v:.3g} m/s" if not over_w else None)
        ax.axhline(fixed[r, c], color="k", lw=0.8, ls=":", label="fixed gain")
        ax.set_xlabel("w_r (rad/s)")
        ax.set_title(name, fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.suptitle("Scheduled LQR gains: solid over v_r only (lqr.schedule_w = false), dashed "
                 "designed at each (v_r, w_r)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def schedule_design_text(config) -> str:
    """One or two sentences on how the shipped schedule is designed, from the config."""
    from codegen.config import load_config

    cfg = load_config(config)
    q = cfg.lqr
    v0 = f"{q.v_r_m_s:g} m/s"
    t = f"At and below {v0} the schedule is the fixed gain;"
    if q.schedule_scale == "distance":
        t += (f" above it Q is scaled by (v_r / {v0})^2 (`lqr.schedule_scale = \"distance\"`: "
              "the same loop per metre of path at every speed)")
    elif q.schedule_scale == "lateral":
        t += (f" above it the lateral and heading weights are scaled by (v_r / {v0})^2 "
              "(`lqr.schedule_scale = \"lateral\"`: the same lateral loop per metre of path at "
              "every speed, the along-track weight as designed)")
    else:
        t += " above it the LQR of the same Q (`lqr.schedule_scale = \"none\"`)"
    if q.schedule_drive_lag_s > 0.0:
        t += (f" and the gain is optimised for the loop with a {q.schedule_drive_lag_s:g} s "
              f"wheel-speed lag sampled at {1.0 / cfg.rates.control_dt_s:g} Hz "
              "(`lqr.schedule_drive_lag_s`, codegen/lqr.py lag_aware_gain)")
    return t + "."


def scenario_text(config) -> str:
    """Speed, largest |w_r| and duration of each compared trajectory, from the config."""
    from codegen.trajectories import normalise
    from host.sim import config as SC

    cfg = SC.load(config).base
    out = []
    for sc in SCHED_SCENARIOS:
        i, tc = next((i, t) for i, t in enumerate(cfg.trajectories) if t.name == sc)
        tr = normalise(tc, i)
        w = max(abs(r[3]) for r in tr.segments)
        out.append(f"{sc} {abs(tr.v_m_s):g} m/s, |w_r| <= {w:.3g} rad/s, {tr.duration_s:.1f} s")
    return "; ".join(out)


def disturbance_text(config) -> str:
    """When [sim]'s turn and kicks land, and on which compared trajectory they land after the
    reference has ended (then no controller drives against them any more)."""
    from codegen.trajectories import normalise
    from host.sim import config as SC

    sim = SC.load(config)
    events = ([f"the {sim.turn.amount[0]:g} rad turn at {sim.turn.t_s:g} s"] if sim.turn else [])
    events += [f"a {float(np.hypot(*k.amount)):g} m kick at {k.t_s:g} s" for k in sim.kicks]
    times = ([sim.turn.t_s] if sim.turn else []) + [k.t_s for k in sim.kicks]
    late = []
    for sc in SCHED_SCENARIOS:
        i, tc = next((i, t) for i, t in enumerate(sim.base.trajectories) if t.name == sc)
        dur = normalise(tc, i).duration_s
        n = sum(1 for t in times if t >= dur)
        if n:
            late.append(f"{n} after the end of {sc} ({dur:.1f} s)")
    where = ("; " + ", ".join(late) + ", when no controller drives any more" if late else
             ": each lands while every compared trajectory still runs")
    return ", ".join(events) + where


def section(config, out_dir, level: str = "reduced", workers: int | None = None,
            stream=None) -> str:
    """Runs the sweeps and returns the markdown section (figures written into out_dir)."""
    from host.tools import sweep_summary as SS

    stream = stream or sys.stderr
    if level == "none":
        return ""
    out = Path(out_dir)
    root = out / "sweeps"
    grid, seeds = FIG4[level]
    print(f"report: sweep section ({level}): Fig. 4 Q-tuning on the square", file=stream)
    t4 = _run(config, root / f"fig4-{level}", "square", "lqr", "agm", grid, seeds, workers,
              stream)
    figs = SS.write_plots(t4, root / f"fig4-{level}")
    SS.write_summary(t4, root / f"fig4-{level}")
    keys, rows = SS.summarise(t4)
    L = ["", f"## Sweeps ({level}: `python -m host report --sweep full` for the full grid, "
         f"seeds {FIG4['full'][1]})", "",
         "### Q-tuning (thesis Fig. 4)", "",
         f"Square, LQR, AGM feedback, R = I, alpha_phi = 0; {len(rows)} weight settings x "
         f"seeds {seeds} (table: `{root / f'fig4-{level}' / 'runs.parquet'}`).", ""]
    L += [f"![Fig. 4]({figs[0].relative_to(out)})", f"![Pareto]({figs[1].relative_to(out)})",
          f"![robustness]({figs[2].relative_to(out)})", ""]
    L += ["| alpha_y | alpha_x | RMS error median (m) | p95 (m) | worst (m) | effort median "
          "(rad/s) | diverged |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r[keys[0]]:g} | {r[keys[1]]:g} | {_f(r['rms_tracking_error_m.median'])} | "
                 f"{_f(r['rms_tracking_error_m.p95'])} | {_f(r['rms_tracking_error_m.worst'])} "
                 f"| {_f(r['control_effort_rad_s.median'], 3)} | {r['n_diverged']} |")
    eff = np.array([r["control_effort_rad_s.median"] or np.nan for r in rows])
    err = np.array([r["rms_tracking_error_m.median"] or np.nan for r in rows])
    front = SS.pareto(np.stack([eff, err], axis=1))
    L += ["", "Pareto-optimal settings (no other is better on both error and effort): "
          + ", ".join(f"alpha_y = {rows[i][keys[0]]:g} / alpha_x = {rows[i][keys[1]]:g}"
                      for i in front) + ".", ""]

    print("report: sweep section: fixed vs scheduled LQR vs Klancar", file=stream)
    seeds = SCHED_SEEDS[level]
    results = {}
    for cond, cgrid, scs in CONDITIONS:
        for sc in scs:
            for fb in SCHED_FEEDBACKS:
                for label, ctl, vgrid in VARIANTS:
                    tag = label.replace(" ", "_").translate(str.maketrans("", "", "(),"))
                    t = _run(config, root / f"sched-{level}-{cond}-{sc}-{fb}-{tag}", sc, ctl, fb,
                             vgrid + cgrid, seeds, workers, stream)
                    results[(cond, sc, fb, label)] = _stat(t)
    fig = schedule_figure(results, out / f"schedule_compare_{level}.png")
    gfig = gain_figure(config, out / "schedule_gains.png")
    L += ["### Gain scheduling", "",
          "LQR designed at one operating point (v_r = 0.1 m/s, w_r = 0: the thesis) against "
          "LQR gains scheduled by codegen/lqr.py and interpolated by the core each control step "
          "(`lqr.schedule = true`): over the speed only (`lqr.schedule_w = false`, the default) "
          "and designed at each (v_r, w_r) (`lqr.schedule_w = true`), and Klancar. "
          + schedule_design_text(config) + " Every variant has the same "
          "feedforward u_r (2.18); only the feedback gain differs. figure-eight: a lemniscate, "
          "two laps; s-curve-fast: the thesis's S-curve three times faster, two S's; s-curve "
          "and l-curves: the thesis's slow runs (" + scenario_text(config) + "). Disturbed: "
          "every disturbance of [sim] (" + disturbance_text(config) + "). Undisturbed: kicks "
          "and turn off. "
          f"Seeds {seeds}.", "", f"![gains]({gfig.relative_to(out)})", "",
          f"![scheduling]({fig.relative_to(out)})", "",
          "| condition | scenario | feedback | controller | RMS error median (m) | p95 (m) | "
          "worst (m) | effort (rad/s) | saturated | not ok |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for cond, _, scs in CONDITIONS:
        for sc in scs:
            for fb in SCHED_FEEDBACKS:
                for label, _, _ in VARIANTS:
                    r = results[(cond, sc, fb, label)]
                    L.append(f"| {cond} | {sc} | {fb} | {label} | {_f(r['median'])} | "
                             f"{_f(r['p95'])} | {_f(r['worst'])} | {_f(r['effort'], 3)} | "
                             f"{_f(r['saturated'], 3)} | {r['bad']}/{r['n']} |")
    L += ["", "Verdict (computed from the runs above, not written in advance; paired: the "
          "change of the RMS error seed by seed):", ""]
    goal = {name: {"no_worse": True, "better_fast": True} for name in SCHEDULED}
    for cond, _, scs in CONDITIONS:
        for sc in scs:
            for fb in SCHED_FEEDBACKS:
                a = results[(cond, sc, fb, "fixed LQR")]
                for name in SCHEDULED:
                    b = results[(cond, sc, fb, name)]
                    pr = paired(a, b)
                    if pr is None or a["bad"] or b["bad"]:
                        L.append(f"- {cond} {sc}, {fb}: {name}: runs not ok (fixed "
                                 f"{a['bad']}/{a['n']}, scheduled {b['bad']}/{b['n']})")
                        goal[name]["no_worse"] = goal[name]["better_fast"] = False
                        continue
                    word = verdict_word(pr["median_pct"])
                    L.append(f"- {cond} {sc}, {fb}: {name} is {word} fixed LQR "
                             f"({_f(b['median'])} vs {_f(a['median'])} m median; paired "
                             f"{pr['median_pct']:+.1f} %, seeds from {pr['best_pct']:+.1f} to "
                             f"{pr['worst_pct']:+.1f} %, worse by > {SAME_PCT:g} % on "
                             f"{pr['n_worse']}/{pr['n']})")
                    if pr["median_pct"] > SAME_PCT:
                        goal[name]["no_worse"] = False
                    if sc in FAST and not pr["median_pct"] < -SAME_PCT:
                        goal[name]["better_fast"] = False
    L += ["", "Against the goal \"no worse than fixed LQR anywhere on the sweep and better on "
          "the fast trajectories\" (paired median, +-1 %):", ""]
    for name in SCHEDULED:
        g = goal[name]
        L.append(f"- {name}: no worse anywhere: {'met' if g['no_worse'] else 'NOT met'}; "
                 f"better on every fast case: {'met' if g['better_fast'] else 'NOT met'}")
    L.append("")
    from host.tools.report import claim                 # the span README.md's sweep claims cite

    return claim("sweeps", "\n".join(L), block=True)


def append_to_report(config, out_dir, level: str = "reduced", workers: int | None = None,
                     stream=None) -> None:
    """section() appended to DIR/report.md (the one call `python -m host report` makes)."""
    import time

    t0 = time.perf_counter()
    text = section(config, out_dir, level, workers, stream)
    if text:
        p = Path(out_dir) / "report.md"
        p.write_text(p.read_text() + text)
        print(f"report: {p} (sweep section {level}, {time.perf_counter() - t0:.1f} s)",
              file=stream or sys.stderr)
