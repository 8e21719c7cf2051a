"""Beside DIR/runs.parquet: the summary per setting (median, p95 and worst case over the seeds)
and the figures: the thesis's Fig. 4 (tracking error against control effort over the weights),
the Pareto front of those two, and a robustness map (p95 tracking error over the swept keys).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from host.tools.sweep import SUMMARY_METRICS

UNITS = {"rms_tracking_error_m": "m", "max_tracking_error_m": "m", "final_error_m": "m",
         "yaw_rmse_rad": "rad", "position_estimate_rmse_m": "m", "control_effort_rad_s": "rad/s",
         "rms_control_error_m": "m"}


def _stats(vals: list) -> dict:
    x = np.array([v for v in vals if v is not None], float)
    if not len(x):
        return {"median": None, "p95": None, "worst": None}
    return {"median": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "worst": float(np.max(x))}


def summarise(table) -> tuple[list[str], list[dict]]:
    """Rows of the summary: one per setting, the swept values, run counts per status and, for
    each metric, median / p95 / worst over its seeds (diverged and failed runs excluded from
    the statistics and counted; a setting with any diverged run is not robust)."""
    d = table.to_pydict()
    spec = json.loads(table.schema.metadata[b"nwmr.sweep"])
    keys = spec["keys"]
    by: dict[int, list[int]] = {}
    for i, s in enumerate(d["setting"]):
        by.setdefault(s, []).append(i)
    out = []
    for s in sorted(by):
        idx = by[s]
        row = {"setting": s, **{k: d[k][idx[0]] for k in keys}, "runs": len(idx)}
        for st in ("ok", "diverged", "failed"):
            row[f"n_{st}"] = sum(1 for i in idx if d["status"][i] == st)
        for m in SUMMARY_METRICS:
            st = _stats([d[m][i] for i in idx])
            for k, v in st.items():
                row[f"{m}.{k}"] = v
        out.append(row)
    return keys, out


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def write_summary(table, out: Path) -> list[Path]:
    """DIR/summary.csv (every statistic) and DIR/summary.md (the main ones, with units)."""
    import csv

    keys, rows = summarise(table)
    out = Path(out)
    cols = list(rows[0].keys()) if rows else []
    csv_path = out / "summary.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([json.dumps(r[c]) if isinstance(r[c], list) else
                        ("" if r[c] is None else r[c]) for c in cols])
    md = ["# Sweep summary", "",
          "Per setting, over its seeds: median, 95th percentile and worst case (diverged and "
          "failed runs are counted, not averaged).", ""]
    head = [*keys, "ok/div/fail", "rms track median (m)", "rms track p95 (m)",
            "rms track worst (m)", "max track worst (m)", "yaw RMSE p95 (rad)",
            "effort median (rad/s)"]
    md.append("| " + " | ".join(head) + " |")
    md.append("|" + "---|" * len(head))
    for r in rows:
        cells = [_fmt(r[k]) for k in keys] + [
            f"{r['n_ok']}/{r['n_diverged']}/{r['n_failed']}",
            _fmt(r["rms_tracking_error_m.median"]), _fmt(r["rms_tracking_error_m.p95"]),
            _fmt(r["rms_tracking_error_m.worst"]), _fmt(r["max_tracking_error_m.worst"]),
            _fmt(r["yaw_rmse_rad.p95"]), _fmt(r["control_effort_rad_s.median"])]
        md.append("| " + " | ".join(cells) + " |")
    md_path = out / "summary.md"
    md_path.write_text("\n".join(md) + "\n")
    return [csv_path, md_path]


def pareto(points: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points (minimising both columns), by effort."""
    idx = []
    for i, p in enumerate(points):
        if not np.all(np.isfinite(p)):
            continue
        dominated = np.any(np.all(points <= p, axis=1) & np.any(points < p, axis=1))
        if not dominated:
            idx.append(i)
    return np.array(sorted(idx, key=lambda i: points[i, 0]), int)


def _label(keys, r) -> str:
    return ", ".join(f"{k}={_fmt(r[k])}" for k in keys) or "default"


def write_plots(table, out: Path) -> list[Path]:
    """fig4_error_vs_effort.png, pareto.png, robustness_map.png in DIR."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys, rows = summarise(table)
    out = Path(out)
    paths = []
    eff = np.array([np.nan if r["control_effort_rad_s.median"] is None
                    else r["control_effort_rad_s.median"] for r in rows])
    err = np.array([np.nan if r["rms_tracking_error_m.median"] is None
                    else r["rms_tracking_error_m.median"] for r in rows])
    p95 = np.array([np.nan if r["rms_tracking_error_m.p95"] is None
                    else r["rms_tracking_error_m.p95"] for r in rows])

    # Fig. 4: error against effort, one point per setting (median over seeds, p95 bar)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    sc = ax.scatter(eff, err, c=np.arange(len(rows)), cmap="viridis", zorder=3)
    ax.vlines(eff, err, p95, color="0.7", zorder=2, label="median .. p95 over seeds")
    if len(rows) <= 12:
        for e, t, r in zip(eff, err, rows):
            if np.isfinite(e) and np.isfinite(t):
                ax.annotate(_label(keys, r), (e, t), fontsize=6, xytext=(3, 3),
                            textcoords="offset points")
    ax.set_xlabel("control effort: RMS feedback wheel command (rad/s)")
    ax.set_ylabel("RMS tracking error (m)")
    ax.set_title("Tracking error vs control effort over the swept settings (cf. thesis Fig. 4)",
                 fontsize=9)
    if len(rows) > 1:
        fig.colorbar(sc, ax=ax, label="setting index")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    p = out / "fig4_error_vs_effort.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    # Pareto front of (effort, error)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    pts = np.stack([eff, err], axis=1)
    front = pareto(pts)
    ax.scatter(eff, err, color="0.6", label="settings (median over seeds)")
    if len(front):
        ax.plot(eff[front], err[front], "o-", color="C3", label="Pareto front")
        for i in front[:10]:
            ax.annotate(_label(keys, rows[i]), (eff[i], err[i]), fontsize=6, xytext=(3, -8),
                        textcoords="offset points")
    ax.set_xlabel("control effort (rad/s)")
    ax.set_ylabel("RMS tracking error (m)")
    ax.set_title("Pareto front: no other setting is better on both", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    p = out / "pareto.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    # robustness map
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    numeric = [k for k in keys if all(isinstance(r[k], (int, float)) and not isinstance(r[k], bool)
                                      for r in rows)]
    if len(numeric) >= 2:
        kx, ky = numeric[0], numeric[1]
        xs = sorted({r[kx] for r in rows})
        ys = sorted({r[ky] for r in rows})
        grid = np.full((len(ys), len(xs)), np.nan)
        for r, v in zip(rows, p95):
            j, i = xs.index(r[kx]), ys.index(r[ky])
            # worst p95 over the other swept keys
            grid[i, j] = v if np.isnan(grid[i, j]) else max(grid[i, j], v)
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="magma_r")
        ax.set_xticks(range(len(xs)), [_fmt(x) for x in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [_fmt(y) for y in ys], fontsize=7)
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        fig.colorbar(im, ax=ax, label="p95 RMS tracking error over seeds (m)")
    else:
        d = table.to_pydict()
        seeds = sorted(set(d["seed"]))
        grid = np.full((len(seeds), len(rows)), np.nan)
        for s, sd, v, st in zip(d["setting"], d["seed"], d["rms_tracking_error_m"],
                                d["status"]):
            grid[seeds.index(sd), s] = np.nan if v is None else v
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="magma_r")
        ax.set_xlabel(f"setting ({numeric[0] if numeric else 'index'})")
        if numeric:
            ax.set_xticks(range(len(rows)), [_fmt(r[numeric[0]]) for r in rows], fontsize=7)
        ax.set_ylabel("seed index")
        fig.colorbar(im, ax=ax, label="RMS tracking error (m); blank: diverged/failed")
    ax.set_title("Robustness map", fontsize=9)
    p = out / "robustness_map.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def finite(v) -> bool:
    return v is not None and math.isfinite(v)
