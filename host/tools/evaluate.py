"""The library behind `evaluate` (argparse side: host/cli/evaluate.py): every core estimator
and every baseline on every log with truth, scored as the BROAD
benchmark defines it (host.tools.scoring: RMS total / heading / inclination error in degrees after
removing one constant heading offset, over the `movement` samples that have truth).

Each (log, method) pair is one `replay` (host.tools.replay.replay): the same reader, the same
design at the log's median sample time, the config's [calibration] applied, the same
quaternion output (body -> NWU); the truth may be in any z-up frame (BROAD's is ENU).
Baselines with the settings of the data folder's reference table: VQF defaults (magnetic
disturbance rejection on), x-io Fusion (imufusion) defaults, Madgwick with gain 0.12 (PyPI
ahrs; `replay --baseline madgwick` keeps ahrs' MARG default 0.041), Mahony ahrs defaults.

    python -m host evaluate ../shared/data/broad-dev --json
    python -m host evaluate a.csv.gz b.csv --out build/evaluate/evaluate.json
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from host.errors import UserError

BASELINES = ("vqf", "imufusion", "madgwick", "mahony")
BASELINE_SETTINGS = {"madgwick": {"gain": 0.12}}
METRICS = ("total_deg", "heading_deg", "inclination_deg")
SCORING = ("BROAD (Laidig et al., Data 6(7):72, 2021): error q_est * conj(q_ref) over the "
           "movement samples with finite truth, one constant heading offset (circular mean) "
           "removed; RMS of the total rotation angle, the heading (twist about vertical) and "
           "the inclination (remaining swing), degrees")


def _estimators() -> tuple[str, ...]:
    from host.tools.replay import estimator_names

    return estimator_names()


def all_methods() -> list[str]:
    return list(_estimators()) + list(BASELINES)


def log_files(paths) -> list[Path]:
    out: list[Path] = []
    for s in paths:
        p = Path(s)
        if p.is_dir():
            found = sorted(q for q in p.iterdir()
                           if q.is_file() and (q.name.endswith(".csv") or q.name.endswith(".csv.gz")))
            if not found:
                raise UserError(f"{p}: no *.csv or *.csv.gz log in this folder")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise UserError(f"{p}: no such file or folder (the development recordings are in "
                            "../shared/data/broad-dev/ beside the repository)")
    return out


def evaluate(files, methods=None, config=None, stream=sys.stderr) -> dict:
    from host.tools.replay import LogReader, replay
    from host.core.build import source_hash

    methods = list(methods or all_methods())
    ests = set(_estimators())
    for m in methods:
        if m not in ests and m not in BASELINES:
            raise UserError(f"unknown method {m!r}: choose from {', '.join(all_methods())}")
    files = [Path(f) for f in files]
    with_truth = []
    skipped = []
    for f in files:
        rd = LogReader(f)
        rd.close()
        (with_truth if rd.has_truth else skipped).append(f)
    if not with_truth:
        raise UserError("no log with truth columns qw,qx,qy,qz among " +
                        ", ".join(str(f) for f in files[:3]) + ("..." if len(files) > 3 else ""))
    total = len(with_truth) * len(methods)
    t0 = time.perf_counter()
    trials = []
    k = 0
    for f in with_truth:
        row = {"file": f.name, "path": str(f), "results": {}}
        for m in methods:
            k += 1
            t1 = time.perf_counter()
            kw = ({"estimator": m} if m in ests else
                  {"baseline": m, "baseline_settings": BASELINE_SETTINGS.get(m, {})})
            s = replay(f, config=config, **kw)
            err = s.get("orientation_error", {})
            row["n_samples"], row["rate_hz"] = s["n_samples"], s["rate_hz"]
            row["results"][m] = ({x: err[x] for x in METRICS + ("n_scored",)}
                                 if "total_deg" in err else {"error": err.get("error", "?")})
            cell = (f"{err['total_deg']:.2f} deg total" if "total_deg" in err
                    else "not scored")
            print(f"[{k:3d}/{total}] {f.name[:40]:<40s} {m:<10s} {cell} "
                  f"({time.perf_counter() - t1:.1f} s, {time.perf_counter() - t0:.0f} s in all)",
                  file=stream, flush=True)
        trials.append(row)
    mean = {}
    for m in methods:
        vals = [t["results"][m] for t in trials if "total_deg" in t["results"][m]]
        mean[m] = ({x: float(np.mean([v[x] for v in vals])) for x in METRICS}
                   if len(vals) == len(trials) else None)
    return {
        "methods": methods, "settings": {m: BASELINE_SETTINGS.get(m, "defaults")
                                         for m in methods if m in BASELINES},
        "scoring": SCORING, "units": "degrees (RMS)",
        "frames": "estimates body -> NWU (core, baselines); truth body -> its own z-up frame; "
                  "the heading offset removal makes the two comparable",
        "config": str(config) if config else "codegen/robot.toml",
        "core_source_hash": source_hash(),
        "folders": sorted({str(f.parent) for f in with_truth}),
        "trials": trials, "mean": mean,
        "skipped_without_truth": [str(f) for f in skipped],
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def table_lines(res: dict, markdown: bool = False) -> list[str]:
    """The per-trial table: total / heading / inclination RMS error in degrees per method."""
    methods = res["methods"]
    label = {m: (f"{m} (gain {BASELINE_SETTINGS[m]['gain']:g})" if m in BASELINE_SETTINGS
                 else m) for m in methods}

    def cell(r):
        if r is None or "total_deg" not in r:
            return "-"
        return f"{r['total_deg']:.2f} / {r['heading_deg']:.2f} / {r['inclination_deg']:.2f}"

    rows = [[t["file"].split(".")[0]] + [cell(t["results"].get(m)) for m in methods]
            for t in res["trials"]]
    rows.append(["**mean**" if markdown else "mean"] + [cell(res["mean"].get(m)) for m in methods])
    head = ["log"] + [label[m] for m in methods]
    if markdown:
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(r) + " |" for r in rows]
        return out
    w = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{x}}}" for x in w)
    out = ["RMS orientation error, degrees: total / heading / inclination (BROAD scoring)",
           fmt.format(*head), fmt.format(*["-" * x for x in w])]
    out += [fmt.format(*r) for r in rows]
    return out


#: the core estimators (host.tools.replay.estimator_names)
estimator_names = _estimators
