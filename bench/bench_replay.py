"""CPU seconds of `python -m host replay` on a 100,000-sample log, split into import (with the
filter design), parse, filter and write, before (a git revision, default the commit before
issue 14's replay work) and after (this tree); plus the whole `plot` and `calibrate gyro --csv`
commands on the same log. Prints figures, asserts nothing (speed goals are printed, not
tested).

    .venv/bin/python bench/bench_replay.py [--before REV] [--n 100000] [--repeat 3]

"before" runs REV's own tree, extracted with `git archive` into a temporary folder (its C core
is compiled there on the first run, ~30 s); without git or with --before none, only "after".
CPU = user + system time of the child process (os.wait4), the minimum of --repeat runs: the
figure least disturbed by other load on a shared machine.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
DEFAULT_BEFORE = "835466b"

# The in-process phases: a child script that works with either tree's API.
PHASES = r'''
import sys, time, json
T = time.process_time
F, O = sys.argv[1], sys.argv[2]
t0 = T()
import numpy as np
import host.__main__ as M
M.build_parser()
try:
    import host.tools.replay as R        # host layout of #12
except ImportError:
    import host.cli_replay as R
ti = T()
new = hasattr(R, "LogReader")
if new:
    rd = R.LogReader(F); chunks = list(rd); rd.close()
    t1 = T()
    dt = float(np.median(np.diff(chunks[0].t)))
    t_imp0 = T(); ps = R.load_params(None, dt, None); f = R.CoreFilter(ps, chunks[0].imu[0])
    t_imp1 = T()
    outs = [f.update(c.imu) for c in chunks]
    t2 = T()
    text = "".join(R._fmt_rows(c.t, o[0], o[1]) for c, o in zip(chunks, outs))
    open(O, "w").write(text)
    t3 = T()
else:
    t, imu = R.read_log(F)
    t1 = T()
    from host import params as P
    t_imp0 = T(); ps = P.load(None, imu_dt_s=float(np.median(np.diff(t)))); t_imp1 = T()
    att = R.core_attitude(ps, imu)
    t2 = T()
    text = "t_s,roll,pitch,yaw\n" + "".join(
        f"{ti:.6f},{a:.7g},{b:.7g},{c:.7g}\n" for ti, (a, b, c) in zip(t, att))
    open(O, "w").write(text)
    t3 = T()
print(json.dumps({"import": ti - t0, "design": t_imp1 - t_imp0, "parse": t1 - ti,
                  "filter": t2 - t_imp1, "write": t3 - t2}))
'''


def cpu(cmd, cwd, env=None) -> float:
    """user + system CPU seconds of one child run."""
    p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    err = p.stderr.read().decode(errors="replace")
    p.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed: {err[-400:]}")
    return ru.ru_utime + ru.ru_stime


def best(fn, repeat):
    return min(fn() for _ in range(repeat))


def make_log(path: Path, n: int) -> Path:
    """A robot turning slowly on a level floor, with every column replay, plot and calibrate
    read (t_s, gx..mz, the telemetry columns plot draws)."""
    sys.path.insert(0, str(ROOT))
    from host.tools.monitor import PLOT_COLUMNS

    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.02
    yaw = 0.05 * t
    cols = {"t_s": t, "gx": 0.002 * rng.standard_normal(n), "gy": 0.002 * rng.standard_normal(n),
            "gz": 0.05 + 0.002 * rng.standard_normal(n), "ax": 0.02 * rng.standard_normal(n),
            "ay": 0.02 * rng.standard_normal(n), "az": 9.81 + 0.02 * rng.standard_normal(n),
            "mx": 20 * np.cos(yaw), "my": -20 * np.sin(yaw), "mz": np.full(n, -40.0)}
    for c in PLOT_COLUMNS:
        if c not in cols:
            cols[c] = np.zeros(n)
    cols["tick"] = np.arange(n, dtype=float)
    cols["control_ran"] = (np.arange(n) % 5 == 0).astype(float)
    cols["pose_fb_x_m"] = np.cos(yaw)
    cols["pose_fb_y_m"] = np.sin(yaw)
    cols["yaw_rad"] = (yaw + np.pi) % (2 * np.pi) - np.pi
    names = list(cols)
    data = np.column_stack([cols[c] for c in names])
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.7g")
    return path


def tree_for(rev: str, tmp: Path) -> Path | None:
    if rev == "none" or shutil.which("git") is None:
        return None
    d = tmp / f"tree-{rev}"
    d.mkdir()
    arch = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True)
    if arch.returncode != 0:
        print(f"(no 'before': git archive {rev} failed)", file=sys.stderr)
        return None
    subprocess.run(["tar", "-x", "-C", str(d)], input=arch.stdout, check=True)
    return d


def measure(tree: Path, log: Path, tmp: Path, repeat: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    out = tmp / "est.csv"
    # warm-up: builds the C core of that tree, fills caches (font cache, design cache)
    cpu([PY, "-m", "host", "replay", str(log), "--out", str(out)], tree, env)
    res = {}
    cache = tree / "build" / "cache" / "replay-params"
    if cache.is_dir():
        def cold():
            shutil.rmtree(cache, ignore_errors=True)
            return cpu([PY, "-m", "host", "replay", str(log), "--out", str(out)], tree, env)
        res["replay_cold"] = best(cold, repeat)
        cpu([PY, "-m", "host", "replay", str(log), "--out", str(out)], tree, env)
    res["replay"] = best(lambda: cpu([PY, "-m", "host", "replay", str(log), "--out", str(out)],
                                     tree, env), repeat)
    res["startup"] = best(lambda: cpu([PY, "-c", "import numpy, host.__main__ as m; "
                                       "m.build_parser()"], tree, env), repeat)
    script = tmp / "phases.py"
    script.write_text(PHASES)
    import json

    runs = []
    for _ in range(repeat):
        p = subprocess.run([PY, str(script), str(log), str(out)], cwd=tree, env=env,
                           capture_output=True, text=True, check=True)
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
    res["phases"] = {k: min(r[k] for r in runs)
                     for k in ("import", "design", "parse", "filter", "write")}
    res["plot"] = best(lambda: cpu([PY, "-m", "host", "plot", str(log), "--out",
                                    str(tmp / "plots")], tree, env), repeat)
    res["calibrate"] = best(lambda: cpu([PY, "-m", "host", "calibrate", "gyro", "--csv",
                                         str(log)], tree, env), repeat)
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=DEFAULT_BEFORE, help="git revision, or 'none'")
    ap.add_argument("--n", type=int, default=100_000, help="samples in the log")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        log = make_log(tmp / "log.csv", a.n)
        size_mb = log.stat().st_size / 1e6
        ncols = log.open().readline().count(",") + 1
        trees = {"after": ROOT}
        old = tree_for(a.before, tmp)
        if old is not None:
            trees = {f"before ({a.before})": old, "after": ROOT}
        res = {k: measure(v, log, tmp, a.repeat) for k, v in trees.items()}
    cols = list(res)
    print(f"CPU seconds (user + system, best of {a.repeat}) for a {a.n:,}-sample log "
          f"({size_mb:.1f} MB, {ncols} columns)")
    rows = [
        ("replay --out, whole command", lambda r: r["replay"]),
        ("replay, design cache cleared", lambda r: r.get("replay_cold")),
        ("  python + numpy + CLI parser alone", lambda r: r["startup"]),
        ("  in-process: import", lambda r: r["phases"]["import"]),
        ("  in-process: filter design + core set-up", lambda r: r["phases"]["design"]),
        ("  in-process: parse (read + check)", lambda r: r["phases"]["parse"]),
        ("  in-process: filter (C core)", lambda r: r["phases"]["filter"]),
        ("  in-process: write (format + file)", lambda r: r["phases"]["write"]),
        ("plot (5 PNGs)", lambda r: r["plot"]),
        ("calibrate gyro --csv", lambda r: r["calibrate"]),
    ]
    w = max(len(r[0]) for r in rows)
    print(f"{'':<{w}}  " + "  ".join(f"{c:>16s}" for c in cols))
    for name, f in rows:
        vals = [f(res[c]) for c in cols]
        print(f"{name:<{w}}  " + "  ".join(f"{v:>14.3f} s" if v is not None else f"{'-':>16s}"
                                           for v in vals))
    print("(in-process phases exclude the interpreter start; 'design' after is with a warm "
          "design cache, before it includes the LQR design; target: whole replay < 0.5 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
