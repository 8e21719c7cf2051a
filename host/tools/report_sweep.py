"""The sweep section of the report (`python -m host report --sweep reduced|full|none`):
the thesis's Fig. 4 (Q-tuning on the square: tracking error against control effort over
alpha_x, alpha_y) with its Pareto front and robustness map, and fixed LQR vs scheduled LQR vs
Klancar on trajectories whose speed and curvature vary. Every number comes from
`python -m host sweep` runs (host/tools/sweep.py) under DIR/sweeps/, so the tables there are the
report's sources. "reduced" (make's default) is a few seeds on a small grid; "full" the
larger grid with 20 seeds.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

LEVELS = ("none", "reduced", "full")

FIG4 = {"reduced": (["lqr.q_diag[1]=10,50,200", "lqr.q_diag[0]=0.5,1,4"], "1-2"),
        "full": (["lqr.q_diag[1]=5,10,25,50,100,200", "lqr.q_diag[0]=0.25,0.5,1,2,4"], "1-20")}
SCHED_SCENARIOS = ("figure-eight", "s-curve-fast", "l-curves")
SCHED_FEEDBACKS = ("truth", "agm")
SCHED_SEEDS = {"reduced": "1-2", "full": "1-20"}
VARIANTS = (("fixed LQR", "lqr", "false"), ("scheduled LQR", "lqr", "true"),
            ("Klancar", "klancar", "false"))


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
    div = sum(1 for i in sel if d["status"][i] != "ok")
    return {"n": len(sel), "bad": div,
            "median": float(np.median(x)) if len(x) else None,
            "p95": float(np.percentile(x, 95)) if len(x) else None,
            "worst": float(np.max(x)) if len(x) else None,
            "effort": float(np.median(eff)) if len(eff) else None}


def _f(v, nd=4) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def schedule_figure(results: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(SCHED_FEEDBACKS), figsize=(10, 4), sharey=False)
    for ax, fb in zip(np.atleast_1d(axes), SCHED_FEEDBACKS):
        width = 0.26
        for k, (label, _, _) in enumerate(VARIANTS):
            med = [results[(sc, fb, label)]["median"] or np.nan for sc in SCHED_SCENARIOS]
            p95 = [results[(sc, fb, label)]["p95"] or np.nan for sc in SCHED_SCENARIOS]
            xs = np.arange(len(SCHED_SCENARIOS)) + (k - 1) * width
            ax.bar(xs, med, width, label=label)
            ax.errorbar(xs, med, yerr=[np.zeros(len(med)), np.array(p95) - np.array(med)],
                        fmt="none", ecolor="k", capsize=2, lw=0.8)
        ax.set_xticks(np.arange(len(SCHED_SCENARIOS)), SCHED_SCENARIOS)
        ax.set_ylabel("RMS tracking error (m): median, bar to p95")
        ax.set_title(f"feedback {fb}", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.suptitle("Fixed vs scheduled LQR vs Klancar over seeds", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
    results = {}
    for sc in SCHED_SCENARIOS:
        for fb in SCHED_FEEDBACKS:
            for label, ctl, sched in VARIANTS:
                name = f"sched-{level}-{sc}-{fb}-{ctl}-{sched}"
                t = _run(config, root / name, sc, ctl, fb, [f"lqr.schedule={sched}"],
                         SCHED_SEEDS[level], workers, stream)
                results[(sc, fb, label)] = _stat(t)
    fig = schedule_figure(results, out / f"schedule_compare_{level}.png")
    L += ["### Gain scheduling", "",
          "LQR designed at one operating point (v_r = 0.1 m/s, w_r = 0: the thesis) against "
          "LQR gains scheduled over (v_r, w_r) (`lqr.schedule = true`, the table of "
          "codegen/lqr.py interpolated by the core each control step) and Klancar, with every "
          f"disturbance of [sim], seeds {SCHED_SEEDS[level]}. figure-eight: a lemniscate at "
          "0.35 m/s, |w_r| up to 0.69 rad/s; s-curve-fast: the S-curve at 0.3 m/s, 0.3 rad/s; "
          "l-curves: the thesis's slow run.", "", f"![scheduling]({fig.relative_to(out)})", "",
          "| scenario | feedback | controller | RMS error median (m) | p95 (m) | worst (m) | "
          "effort (rad/s) | diverged |", "|---|---|---|---|---|---|---|---|"]
    for sc in SCHED_SCENARIOS:
        for fb in SCHED_FEEDBACKS:
            for label, _, _ in VARIANTS:
                s = results[(sc, fb, label)]
                L.append(f"| {sc} | {fb} | {label} | {_f(s['median'])} | {_f(s['p95'])} | "
                         f"{_f(s['worst'])} | {_f(s['effort'], 3)} | {s['bad']}/{s['n']} |")
    L += ["", "Verdict (computed from the table above, not written in advance):", ""]
    for sc in SCHED_SCENARIOS:
        for fb in SCHED_FEEDBACKS:
            a = results[(sc, fb, "fixed LQR")]["median"]
            b = results[(sc, fb, "scheduled LQR")]["median"]
            if a is None or b is None:
                L.append(f"- {sc}, {fb}: a variant diverged on every seed")
                continue
            rel = (b - a) / a * 100.0
            word = ("better than" if rel < -1.0 else "worse than" if rel > 1.0
                    else "no different (within 1 %) from")
            ra, rb = results[(sc, fb, "fixed LQR")], results[(sc, fb, "scheduled LQR")]
            L.append(f"- {sc}, {fb}: scheduled LQR is {word} fixed LQR "
                     f"({_f(b)} vs {_f(a)} m median, {rel:+.1f} %; not ok: "
                     f"{rb['bad']}/{rb['n']} vs {ra['bad']}/{ra['n']} runs)")
    L.append("")
    from host.tools.report import claim                 # the span README.md's sweep claims cite

    return claim("sweeps", "\n".join(L))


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
