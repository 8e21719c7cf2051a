"""`python -m host sweep`: the table against `simulate --json`, identical tables for 1 and 2
local workers and a test-started 2-worker Dask cluster, resume after an interruption, bad keys
and values refused before any run, diverged and failed runs as rows, summary statistics against
numpy on the table, and the argument parsers."""
import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from host.cli import sweep as sweep_cli
from host.tools import sweep
from host.__main__ import main
from host.errors import UserError
from sim_helpers import ROOT

pq = pytest.importorskip("pyarrow.parquet")

GRID = ["--scenario", "square", "--grid", "lqr.q_diag[1]=10,50", "--seeds", "1-2", "--quiet",
        "--no-plots"]


def _table(out):
    t = sweep.read_table(out).to_pydict()
    for k in sweep.TIMING_KEYS:
        assert all(v is None or v > 0 for v in t.pop(k))
    return t


def _sweep(out, *args, env=None):
    return subprocess.run([sys.executable, "-m", "host", "sweep", *args, "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, **(env or {})})


def test_default_setting_seed_1_is_exactly_simulate_seed_1(tmp_path):
    sim = subprocess.run([sys.executable, "-m", "host", "simulate", "--seed", "1", "--json"],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert sim.returncode == 0, sim.stderr
    want = json.loads(sim.stdout)
    assert main(["sweep", "--seeds", "1", "--workers", "1", "--quiet", "--no-plots",
                 "--out", str(tmp_path / "d")]) == 0
    t = sweep.read_table(tmp_path / "d").to_pylist()
    assert len(t) == 1
    row = t[0]
    assert row["status"] == "ok" and row["seed"] == 1
    for k, v in want.items():
        if k in sweep.TIMING_KEYS:
            continue
        got = json.loads(row[k]) if k in sweep.NESTED_KEYS else row[k]
        assert got == v, k                     # exactly, not approximately


def test_workers_1_and_2_give_the_same_table_and_columns(tmp_path):
    assert main(["sweep", *GRID, "--workers", "1", "--out", str(tmp_path / "w1")]) == 0
    assert main(["sweep", *GRID, "--workers", "2", "--out", str(tmp_path / "w2")]) == 0
    a, b = _table(tmp_path / "w1"), _table(tmp_path / "w2")
    assert a == b
    assert a["lqr.q_diag[1]"] == [10.0, 10.0, 50.0, 50.0]
    assert a["seed"] == [1, 2, 1, 2]
    assert set(a["status"]) == {"ok"}
    # the swept key reached the design: another LQR weight gives another closed loop
    assert a["rms_tracking_error_m"][0] != a["rms_tracking_error_m"][2]


def test_interrupted_sweep_resumes_without_losing_finished_runs(tmp_path):
    out = tmp_path / "r"
    args = ["--scenario", "square", "--grid", "yaw_kf.q=0.005,0.01,0.02", "--seeds", "1-2",
            "--workers", "1", "--no-plots"]
    first = _sweep(out, *args, env={"NWMR_SWEEP_INTERRUPT_AFTER": "3"})
    assert first.returncode == 130, first.stderr
    shards = sorted((out / "shards").glob("*.json"))
    assert len(shards) == 3 and not (out / "runs.parquet").exists()
    before = {p.name: (p.stat().st_mtime_ns, p.read_text()) for p in shards}
    second = _sweep(out, *args)
    assert second.returncode == 0, second.stderr
    assert "3 already done" in second.stderr
    for p in shards:                    # the finished runs were kept, not run again
        assert (p.stat().st_mtime_ns, p.read_text()) == before[p.name]
    whole = _sweep(tmp_path / "w", *args)
    assert whole.returncode == 0, whole.stderr
    assert _table(out) == _table(tmp_path / "w")
    # a different sweep into the same folder is refused
    other = _sweep(out, *args[:-3], "--seeds", "1-3", "--no-plots")
    assert other.returncode == 2 and "different sweep" in other.stderr


@pytest.mark.parametrize("args,needle", [
    (["--grid", "yaw_kf.nope=1,2"], "unknown config key 'yaw_kf.nope'"),
    (["--grid", "yaw_kf.q=-1"], "yaw_kf.q"),
    (["--grid", "yaw_kf.q=abc,0.1"], "expected a number"),
    (["--grid", "lqr.q_diag[7]=1"], "out of range"),
    (["--grid", "lqr.q_diag=[1,2]"], "list of 3"),
    (["--grid", "yaw_kf.q"], "KEY=v1,v2"),
    (["--random", "yaw_kf.q=0.1:0.01", "--samples", "3"], "lo must be <= hi"),
    (["--random", "yaw_kf.q=0.01:0.1"], "--samples"),
    (["--seeds", "3-1"], "backwards"),
    (["--scenario", "circle"], "unknown scenario"),
    (["--workers", "0"], "--workers"),
])
def test_bad_input_is_one_line_exit_2_before_any_run(tmp_path, args, needle):
    out = tmp_path / "bad"
    r = _sweep(out, *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not (out / "shards").exists()


def test_diverged_and_failed_runs_are_rows(tmp_path, monkeypatch):
    from host.sim import runner

    real = runner.simulate

    def flaky(cfg, scenario, controller, feedback, *, seed=None, **kw):
        if seed == 2:
            raise FloatingPointError("plant blew up")
        return real(cfg, scenario, controller, feedback, seed=seed, **kw)

    monkeypatch.setattr(runner, "simulate", flaky)
    assert main(["sweep", "--scenario", "square", "--grid",
                 "sim.metrics.divergence_m=0.05,5.0", "--seeds", "1-2", "--workers", "1",
                 "--quiet", "--no-plots", "--out", str(tmp_path / "d")]) == 0
    t = sweep.read_table(tmp_path / "d").to_pydict()
    assert t["status"] == ["diverged", "failed", "ok", "failed"]
    assert t["rms_tracking_error_m"][0] is None and t["rms_tracking_error_m"][2] > 0
    assert "FloatingPointError: plant blew up" in t["error"][1]


def test_summary_statistics_and_plots(tmp_path):
    from host.tools import sweep_summary

    assert main(["sweep", "--scenario", "square", "--grid", "lqr.q_diag[1]=10,50",
                 "--grid", "lqr.q_diag[0]=0.5,1", "--seeds", "1-3", "--workers", "2",
                 "--quiet", "--out", str(tmp_path)]) == 0
    t = sweep.read_table(tmp_path)
    d = t.to_pydict()
    keys, rows = sweep_summary.summarise(t)
    assert keys == ["lqr.q_diag[1]", "lqr.q_diag[0]"] and len(rows) == 4
    for r in rows:
        x = np.array([v for s, v in zip(d["setting"], d["rms_tracking_error_m"])
                      if s == r["setting"]])
        assert r["rms_tracking_error_m.median"] == pytest.approx(np.median(x))
        assert r["rms_tracking_error_m.p95"] == pytest.approx(np.percentile(x, 95))
        assert r["rms_tracking_error_m.worst"] == pytest.approx(np.max(x))
    for name in ("summary.csv", "summary.md", "fig4_error_vs_effort.png", "pareto.png",
                 "robustness_map.png"):
        assert (tmp_path / name).stat().st_size > 100, name
    # more weight on e_y: more effort (thesis 3.2.2: higher alpha, higher control effort)
    eff = {(r["lqr.q_diag[1]"], r["lqr.q_diag[0]"]): r["control_effort_rad_s.median"]
           for r in rows}
    assert eff[(50.0, 1.0)] > eff[(10.0, 1.0)]


def test_pareto_front_against_brute_force():
    from host.tools.sweep_summary import pareto

    rng = np.random.default_rng(0)
    pts = rng.random((40, 2))
    front = set(pareto(pts).tolist())
    for i, p in enumerate(pts):
        dominated = any(np.all(q <= p) and np.any(q < p) for q in pts)
        assert (i in front) == (not dominated)


def test_dask_cluster_gives_the_same_table(tmp_path):
    distributed = pytest.importorskip("distributed")
    args = ["--scenario", "square", "--grid", "yaw_kf.q=0.005,0.02", "--seeds", "1-2",
            "--no-plots"]
    local = _sweep(tmp_path / "local", *args, "--workers", "2")
    assert local.returncode == 0, local.stderr
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        r = _sweep(tmp_path / "dask", *args, "--dask", cluster.scheduler_address)
        assert r.returncode == 0, r.stderr
        with distributed.Client(cluster) as c:
            assert len(c.scheduler_info()["workers"]) == 2
            # the runs happened in the cluster's worker processes (each keeps the configs of
            # the settings it ran), not in the sweep command's own process
            ran = c.run(lambda: len(__import__("host.tools.sweep", fromlist=["_"])._CFG_CACHE))
            assert sum(ran.values()) >= 1, ran
    assert _table(tmp_path / "dask") == _table(tmp_path / "local")
    bad = _sweep(tmp_path / "nowhere", *args, "--dask", "tcp://127.0.0.1:9")
    assert bad.returncode == 2 and "cannot reach" in bad.stderr


def test_parsers():
    """The flags' text is read by host/cli/sweep.py; the library takes values (SweepSpec)."""
    assert sweep_cli.parse_seeds("1-3") == [1, 2, 3]
    assert sweep_cli.parse_seeds("1,4,7") == [1, 4, 7]
    assert sweep_cli.parse_seeds("1-3,10,2") == [1, 2, 3, 10]
    assert sweep_cli.parse_grid("yaw_kf.q=0.005,0.01") == ("yaw_kf.q", [0.005, 0.01])
    assert sweep_cli.parse_grid("lqr.q_diag=[1,50,0],[1,100,0]") == (
        "lqr.q_diag", [[1, 50, 0], [1, 100, 0]])
    assert sweep_cli.parse_grid("yaw_kf.mode=steady,recursive") == ("yaw_kf.mode",
                                                              ["steady", "recursive"])
    assert sweep_cli.parse_random("yaw_kf.q=0.001:0.1") == ("yaw_kf.q", 0.001, 0.1)
    with pytest.raises(UserError):
        sweep_cli.parse_seeds("a-b")
    assert sweep_cli.spec(None, "square", "lqr", "agm", ["yaw_kf.q=0.005,0.01"], seeds="1-2") == \
        sweep.SweepSpec(scenario="square", grid=[("yaw_kf.q", [0.005, 0.01])], random=[], seeds=[1, 2])


def test_a_spec_of_values_is_checked_like_the_flags():
    for bad, msg in (({"seeds": []}, "no seeds"), ({"seeds": [1, -2]}, ">= 0"),
                     ({"seeds": [1, 1]}, "twice"),
                     ({"random": [("yaw_kf.q", 0.2, 0.1)], "samples": 2}, "lo <= hi"),
                     ({"grid": [("yaw_kf.q", [0.01]), ("yaw_kf.q", [0.02])]}, "swept twice"),
                     ({"grid": [("yaw_kf.nope", [1])]}, "yaw_kf.nope")):
        with pytest.raises(UserError, match=msg):
            sweep.build(sweep.SweepSpec(scenario="square", **bad))


def test_random_settings_are_seeded_and_in_range():
    rnd = [("yaw_kf.q", 0.001, 0.1), ("accel_kf.zvu_buffer", 2, 8)]
    a = sweep.build(sweep.SweepSpec(scenario="square", random=rnd, samples=6, sample_seed=3))
    b = sweep.build(sweep.SweepSpec(scenario="square", random=rnd, samples=6, sample_seed=3))
    assert a.settings == b.settings and len(a.settings) == 6
    for q, z in a.settings:
        assert 0.001 <= q <= 0.1 and isinstance(z, int) and 2 <= z <= 8
    c = sweep.build(sweep.SweepSpec(scenario="square", random=rnd[:1], samples=6, sample_seed=4))
    assert [s[0] for s in c.settings] != [s[0] for s in a.settings]


def test_resume_refuses_shards_of_other_code(tmp_path, monkeypatch):
    sw = sweep.build(sweep.SweepSpec(scenario="square", grid=[("yaw_kf.q", [0.01])]))
    sweep.prepare_out(sw, tmp_path)
    sweep.prepare_out(sw, tmp_path)                      # same sweep, same code: resumes
    monkeypatch.setattr(sweep, "code_fingerprint", lambda: "0" * 16)
    with pytest.raises(UserError, match="other code"):
        sweep.prepare_out(sw, tmp_path)


def test_estimator_choice_reaches_the_runs(tmp_path):
    from host.sim import runner

    names = runner.estimator_names()
    if "thesis" not in names:
        pytest.skip("the core offers one estimator")
    assert main(["sweep", "--scenario", "square", "--grid", "yaw_kf.q=0.005,0.05",
                 "--estimator", "thesis", "--seeds", "1", "--workers", "1", "--quiet",
                 "--no-plots", "--out", str(tmp_path / "d")]) == 0
    t = sweep.read_table(tmp_path / "d").to_pydict()
    # through the thesis yaw KF, its q changes the fused yaw
    assert t["yaw_rmse_rad"][0] != t["yaw_rmse_rad"][1]
    r = _sweep(tmp_path / "bad", "--estimator", "nope")
    assert r.returncode == 2 and "estimator" in r.stderr


@pytest.mark.slow
def test_report_sweep_section_has_the_figures_and_a_verdict_computed_from_its_table(
        tmp_path, monkeypatch):
    """The report's sweep section on a tiny grid: Fig. 4, Pareto, robustness, the gain and the
    comparison figures are written and linked, and every verdict line agrees with the medians
    of the table above it (one seed, truth feedback: paired = ratio of medians)."""
    import re

    from host.tools import report_sweep

    monkeypatch.setitem(report_sweep.FIG4, "reduced", ([("lqr.q_diag[1]", [10, 50]),
                                                         ("lqr.q_diag[0]", [1])], (1, 1)))
    monkeypatch.setitem(report_sweep.SCHED_SEEDS, "reduced", (1, 1))
    monkeypatch.setattr(report_sweep, "SCHED_FEEDBACKS", ("truth",))
    monkeypatch.setattr(report_sweep, "CONDITIONS", (
        ("disturbed", [], ("s-curve-fast",)),
        ("undisturbed", [("sim.kicks.enabled", [False]),
                         ("sim.angular_disturbance.enabled", [False])], ("s-curve-fast",))))
    text = report_sweep.section(None, tmp_path, "reduced", workers=1, stream=io.StringIO())
    for png in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (tmp_path / png).stat().st_size > 1000, png
    assert {"Fig. 4", "Pareto", "robustness", "gains", "scheduling"} <= set(
        re.findall(r"!\[([^\]]*)\]", text))
    med = {}
    for m in re.finditer(r"^\| (\w+) \| (s-curve-fast) \| truth \| ([^|]+) \| ([0-9.]+) \|",
                         text, re.M):
        med[(m.group(1), m.group(3).strip())] = float(m.group(4))
    assert len(med) == 2 * len(report_sweep.VARIANTS)
    n = 0
    for m in re.finditer(r"^- (\w+) s-curve-fast, truth: (.+?) is (better than|worse than|"
                         r"the same as|not shown to differ from) fixed LQR", text, re.M):
        cond, name, word = m.groups()
        rel = 100 * (med[(cond, name)] / med[(cond, "fixed LQR")] - 1)
        # truth feedback: no noise, every seed the same change, judged by its sign
        want = "better than" if rel < -0.05 else "worse than" if rel > 0.05 else None
        assert want is None or word == want, (m.group(0), rel)
        n += 1
    assert n == 2 * len(report_sweep.SCHEDULED)
    assert text.count("no worse anywhere:") == len(report_sweep.SCHEDULED)
    assert "Kick recoveries against the best found" in text
    rows = re.findall(r"^\| s-curve-fast \| (.+?) \| 20 \| 21-30\.0 \| ([0-9.]+) \| ([0-9.]+) \| "
                      r"([0-9.]+) \|", text, re.M)
    assert {r[0] for r in rows} == {v[0] for v in report_sweep.VARIANTS}
    for _, ctl, replay, best in rows:
        assert abs(float(replay) / float(ctl) - 1) < 2e-3 and float(best) > 0.0


def test_paired_changes_are_judged_by_sign_when_noiseless_and_by_a_test_when_noisy():
    from host.tools import report_sweep

    rng = np.random.default_rng(3)
    assert report_sweep.significance(np.zeros(20)) == ("identical", 1.0)
    assert report_sweep.significance(np.full(20, -0.7)) == ("deterministic", 0.0)
    assert report_sweep.judge(-0.7, "deterministic", 0.0, 20) == "better"
    assert report_sweep.judge(+0.2, "deterministic", 0.0, 20) == "worse"
    assert report_sweep.judge(0.0, "identical", 1.0, 20) == "same"
    # a -1 % change under 2 % noise over 100 seeds is found; pure noise is not a change
    kind, p = report_sweep.significance(-1.0 + 2.0 * rng.standard_normal(100))
    assert kind == "noisy" and p < 1e-3 and report_sweep.judge(-1.0, kind, p, 100) == "better"
    kind, p = report_sweep.significance(2.0 * rng.standard_normal(100))
    assert p > report_sweep.ALPHA and report_sweep.judge(0.1, kind, p, 100) == "not shown"
    # with 2 seeds no signed-rank test can reach ALPHA: not shown, never "the same"
    kind, p = report_sweep.significance(np.array([-3.0, -5.0]))
    assert kind == "noisy" and report_sweep.judge(-4.0, kind, p, 2) == "not shown"


def test_holm_adjusts_as_the_step_down_procedure():
    from host.tools import report_sweep

    assert report_sweep.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert report_sweep.holm([]) == [] and report_sweep.holm([0.2]) == [0.2] and report_sweep.holm([0.6, 0.6]) == [1.0, 1.0]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc malloc")
def test_keep_heap_spares_a_runs_page_faults():
    """After keep_heap (what every sweep worker does first) a run after the first touches no
    fresh pages. The control run has glibc trim the heap top at every free (M_TRIM_THRESHOLD 0,
    what the default dynamic threshold does or not depending on where the heap top lies): the
    next run then faults its arrays in again (measured: about 400 faults per l-curves run), so
    a keep_heap that kept nothing fails the first assertion."""
    code = ("import ctypes, resource, sys\n"
            "from host.tools import sweep\n"
            "from host.sim import config, runner, metrics\n"
            "if sys.argv[1] == 'keep':\n"
            "    kept = sweep.keep_heap()\n"
            "else:                                   # M_TRIM_THRESHOLD (-1) = 0\n"
            "    kept = bool(ctypes.CDLL(None).mallopt(-1, 0))\n"
            "cfg = config.load()\n"
            "for s in (1, 2, 3):\n"
            "    metrics.compute(runner.simulate(cfg, 'l-curves', 'lqr', 'agm', seed=s))\n"
            "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
            "for s in range(4, 14):\n"
            "    metrics.compute(runner.simulate(cfg, 'l-curves', 'lqr', 'agm', seed=s))\n"
            "print(kept, (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / 10)\n")
    out = {}
    for mode in ("keep", "trim"):
        r = subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True,
                           timeout=300, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        assert r.returncode == 0, r.stderr[-2000:]
        kept, faults = r.stdout.split()
        out[mode] = (kept, float(faults))
    assert out["trim"][0] == "True" and out["trim"][1] > 100, out     # the control faults
    assert out["keep"][0] == "True" and out["keep"][1] < 20, out


def test_setting_text_is_a_fresh_parse_with_the_values_set_and_leaves_the_base_alone():
    """setting_text edits one shared tomlkit document and puts the replaced items back: each
    text equals setting the values on a fresh parse, whatever was asked before it."""
    import tomlkit

    base = (ROOT / "codegen" / "robot.toml").read_text()
    cases = [(["lqr.q_diag[1]", "yaw_kf.q"], [7.5, 0.25]), (["yaw_kf.q"], [0.5]),
             (["lqr.q_diag[1]"], [2.0]), ([], [])]
    for keys, values in cases * 2:
        fresh = tomlkit.parse(base)
        for k, v in zip(keys, values):
            parts, idx = sweep._split_key(k)
            t = fresh
            for p in parts[:-1]:
                t = t[p]
            if idx is None:
                t[parts[-1]] = v
            else:
                t[parts[-1]][idx] = v
        sweep._setting_text.cache_clear()           # not the memo: the shared document
        assert sweep.setting_text(base, keys, values) == tomlkit.dumps(fresh), keys
    assert tomlkit.dumps(sweep._base_doc(base)) == base
