"""Closed-loop speed for sweeps: the fast loop (C core + C plant, what `simulate` and `sweep`
run) beside today's runner (C core + NumPy plant, `simulate(..., plant="python")`), per core,
and a sweep's scaling over 1, 2 and 4 local workers. Prints figures only (goals: >= 20,000x
real time per core on l-curves; a 10,000-run sweep in < 5 min on 8 cores).

"Per core" is CPU time of this process (time.process_time), so other load on the machine does
not count against it; wall-clock figures are printed beside it.

    .venv/bin/python bench/bench_sweep.py [--runs N] [--sweep-runs N] [--workers 1,2,4]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from host.sim import config as C  # noqa: E402
from host.sim import metrics as M  # noqa: E402
from host.sim import runner as R  # noqa: E402


def per_run(cfg, scenario: str, plant: str, runs: int) -> tuple[float, float, float]:
    """(simulated s per run, CPU s per run, wall s per run) for simulate + metrics."""
    R.simulate(cfg, scenario, "lqr", "agm", plant=plant)          # warm up, design cached
    c0, w0 = time.process_time(), time.perf_counter()
    for s in range(runs):
        res = R.simulate(cfg, scenario, "lqr", "agm", seed=100 + s, plant=plant)
        M.compute(res)
    c1, w1 = time.process_time(), time.perf_counter()
    return float(res.t[-1]), (c1 - c0) / runs, (w1 - w0) / runs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=40, help="runs per figure (default 40)")
    ap.add_argument("--sweep-runs", type=int, default=2000,
                    help="runs of the scaling sweep (default 2000: 10 settings x 200 seeds)")
    ap.add_argument("--workers", default="1,2,4", help="worker counts to time (default 1,2,4)")
    args = ap.parse_args()
    cfg = C.load()
    print(f"closed loop, lqr + agm feedback, simulate + metrics per run ({args.runs} runs), "
          f"{os.cpu_count()} cores here")
    print(f"{'scenario':9s} {'plant':7s} {'sim s':>6s} {'CPU ms/run':>11s} "
          f"{'x real time/core':>17s} {'wall ms/run':>12s} {'x wall':>8s}")
    for sc in C.SCENARIOS:
        for plant, label in (("c", "C"), ("python", "NumPy")):
            n = args.runs if plant == "c" else max(3, args.runs // 8)
            sim_s, cpu, wall = per_run(cfg, sc, plant, n)
            print(f"{sc:9s} {label:7s} {sim_s:6.1f} {cpu * 1e3:11.2f} {sim_s / cpu:17.0f} "
                  f"{wall * 1e3:12.2f} {sim_s / wall:8.0f}")
    print("goal: l-curves with the C plant >= 20000x real time per core")

    from host import sweep as S

    seeds = max(1, args.sweep_runs // 10)
    grid = ["yaw_kf.q=" + ",".join(f"{0.002 * (i + 1):g}" for i in range(10))]
    sw = S.build(None, "l-curves", "lqr", "agm", grid, [], None, 0, f"1-{seeds}")
    print(f"\nsweep scaling: {sw.n_runs} l-curves runs ({len(sw.settings)} settings x "
          f"{len(sw.seeds)} seeds), wall clock including process start-up of the pool")
    print(f"{'workers':>7s} {'wall s':>8s} {'runs/s':>8s} {'speed-up':>9s} "
          f"{'10,000 runs (min)':>18s}")
    base = None
    for w in [int(x) for x in args.workers.split(",")]:
        tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
        try:
            t0 = time.perf_counter()
            S.execute(sw, tmp / "out", workers=w, quiet=True)
            dt = time.perf_counter() - t0
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        base = base or dt
        rate = sw.n_runs / dt
        print(f"{w:7d} {dt:8.2f} {rate:8.1f} {base / dt:9.2f} {10000 / rate / 60:18.1f}")
    print("(speed-up beyond the core count of this machine is not expected; goal: 10,000 runs "
          "< 5 min on 8 cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
