"""Evaluation on logs with truth (issue 8 item 4): replay reads gzip, writes quaternions, takes
--estimator, scores against qw,qx,qy,qz (+ movement) with the BROAD scoring; `evaluate` runs
every estimator and baseline on every log and tabulates; the report shows the table or says
why there is none. The logs are simulated (known truth), so no data folder is needed."""
import gzip
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from host.tools import report
from host.tools import scoring
from host.tools.scoring import quat_about_z
from host.sim import config
from host.sim import runner
from sim_helpers import ROOT

HEADER = "t_s,gx,gy,gz,ax,ay,az,mx,my,mz"


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "host", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def sim():
    return runner.simulate(config.load(), "square", "lqr", "gm", seed=3)


def truth_quat(sim, frame_turn=0.7):
    """The sim's true attitude (level robot: a turn about z by the true yaw) in a z-up frame
    turned by frame_turn from the estimator's: the scoring must not care."""
    return quat_about_z(sim.truth[:, 2] + frame_turn)


@pytest.fixture(scope="module")
def logs(sim, tmp_path_factory):
    d = tmp_path_factory.mktemp("eval")
    q = truth_quat(sim)
    q[:40] = np.nan                                   # tracking drop-out at the start
    mov = (sim.t > 2.0).astype(int)
    rows = [HEADER + ",qw,qx,qy,qz,movement"]
    rows += [f"{t:.6f}," + ",".join(f"{v:.8g}" for v in r) + "," +
             ",".join(f"{v:.9g}" for v in qq) + f",{m}"
             for t, r, qq, m in zip(sim.t, sim.imu, q, mov)]
    plain = d / "a_truth.csv"
    plain.write_text("\n".join(rows) + "\n")
    gz = d / "b_truth.csv.gz"
    gz.write_bytes(gzip.compress(plain.read_bytes()))
    bare = d / "c_no_truth.csv"
    bare.write_text("\n".join([HEADER] + [",".join(r.split(",")[:10]) for r in rows[1:]]) + "\n")
    return d, plain, gz, bare, q, mov


def test_replay_scores_against_the_truth_and_writes_quaternions(logs, sim, tmp_path):
    d, plain, gz, bare, q, mov = logs
    out = tmp_path / "est.csv"
    r = run_cli("replay", str(plain), "--out", str(out), "--json", "--estimator", "thesis")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    err = s["orientation_error"]
    est = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "t_s,roll,pitch,yaw,qw,qx,qy,qz"
    # the quaternion columns are the roll/pitch/yaw columns (Z-Y-X), unit norm
    from host.tools.baselines import euler_quat
    qe = est[:, 4:8]
    np.testing.assert_allclose(np.linalg.norm(qe, axis=1), 1.0, atol=1e-6)
    dots = np.abs(np.sum(qe * euler_quat(est[:, 1], est[:, 2], est[:, 3]), axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)
    # the JSON score is the scoring function on the written estimate and the truth
    ref = scoring.orientation_errors(qe, q, mov)
    for k in ("total_deg", "heading_deg", "inclination_deg", "heading_offset_deg"):
        assert err[k] == pytest.approx(ref[k], abs=2e-3), k
    assert err["n_scored"] == ref["n_scored"] == int(np.sum(mov[40:]))
    # the truth frame is turned by 0.7 rad: removed as the heading offset
    assert err["heading_offset_deg"] == pytest.approx(-np.degrees(0.7), abs=3.0)
    # the thesis filter on its own simulation: a few degrees of heading, ~0 inclination
    assert err["heading_deg"] < 5.0 and err["inclination_deg"] < 1.0
    # gzip: the same samples, the same result
    r2 = run_cli("replay", str(gz), "--json", "--estimator", "thesis")
    assert r2.returncode == 0, r2.stderr
    s2 = json.loads(r2.stdout)
    assert s2["orientation_error"] == err and s2["qw"] == pytest.approx(qe[:, 0].tolist(), abs=1e-6)


def test_replay_vqf_baseline_and_estimator_choice(logs):
    d, plain, *_ = logs
    r = run_cli("replay", str(plain), "--baseline", "vqf", "--json", "--out", "/dev/null")
    assert r.returncode == 0, r.stderr
    e = json.loads(r.stdout)["orientation_error"]
    # the simulated magnetometer is noisy (yaw std 9 deg): a working AHRS stays well below it
    assert e["heading_deg"] < 8.0 and e["inclination_deg"] < 2.0
    for bad, needle in ((["--estimator", "nope"], "unknown estimator"),
                        (["--estimator", "thesis", "--baseline", "vqf"], "not both")):
        r = run_cli("replay", str(plain), *bad)
        assert r.returncode == 2 and needle in r.stderr and len(r.stderr.splitlines()) == 1


def test_evaluate_tabulates_every_method_per_log_and_the_mean(logs):
    d, plain, gz, bare, q, mov = logs
    r = run_cli("evaluate", str(d), "--json", "--methods", "thesis,vqf")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["methods"] == ["thesis", "vqf"]
    assert [t["file"] for t in res["trials"]] == [plain.name, gz.name]
    assert res["skipped_without_truth"] == [str(bare)]
    for m in res["methods"]:
        vals = [t["results"][m]["total_deg"] for t in res["trials"]]
        assert vals[0] == pytest.approx(vals[1])                   # plain and gzip: same log
        assert res["mean"][m]["total_deg"] == pytest.approx(np.mean(vals))
    # the same number replay prints
    one = json.loads(run_cli("replay", str(plain), "--baseline", "vqf", "--json",
                             "--out", "/dev/null").stdout)["orientation_error"]
    assert res["trials"][0]["results"]["vqf"]["total_deg"] == pytest.approx(one["total_deg"])
    # progress: one line per (log, method) on stderr
    assert len([ln for ln in r.stderr.splitlines() if ln.startswith("[")]) == 4
    # human-readable: units and the mean row
    r = run_cli("evaluate", str(plain), "--methods", "vqf")
    assert r.returncode == 0 and "degrees" in r.stdout and "mean" in r.stdout


def test_evaluate_bad_input_is_one_line(logs, tmp_path):
    d, plain, gz, bare, *_ = logs
    for args, needle in (([str(tmp_path / "nope")], "no such file or folder"),
                         ([str(bare)], "no log with truth"),
                         ([str(plain), "--methods", "kalman"], "unknown method")):
        r = run_cli("evaluate", *args)
        assert r.returncode == 2 and needle in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_report_section_shows_the_table_or_names_the_missing_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("NWMR_EVAL_DATA", str(tmp_path / "no-such-data"))
    md = "\n".join(report.evaluation_md(tmp_path / "absent.json"))
    assert "Not evaluated" in md and str(tmp_path / "no-such-data") in md
    (tmp_path / "data").mkdir()
    monkeypatch.setenv("NWMR_EVAL_DATA", str(tmp_path / "data"))
    assert "make evaluate" in "\n".join(report.evaluation_md(tmp_path / "absent.json"))
    # published as docs/results.md: a folder of the repository named from its root
    md = "\n".join(report.evaluation_md(report.ROOT / "build" / "nowhere" / "evaluate.json"))
    assert "in `build/nowhere`" in md and str(report.ROOT) not in md
    res = {"methods": ["thesis", "vqf"], "settings": {"vqf": "defaults"}, "scoring": "BROAD",
           "frames": "z up", "folders": [str(tmp_path / "data")], "wall_s": 1.0,
           "core_source_hash": "old",
           "trials": [{"file": "02_x.csv.gz", "results": {
               "thesis": {"total_deg": 100.0, "heading_deg": 60.0, "inclination_deg": 80.0},
               "vqf": {"total_deg": 0.8, "heading_deg": 0.7, "inclination_deg": 0.4}}}],
           "mean": {"thesis": {"total_deg": 100.0, "heading_deg": 60.0, "inclination_deg": 80.0},
                    "vqf": {"total_deg": 0.8, "heading_deg": 0.7, "inclination_deg": 0.4}}}
    (tmp_path / "e.json").write_text(json.dumps(res))
    md = "\n".join(report.evaluation_md(tmp_path / "e.json"))
    assert "| 02_x | 100.00 / 60.00 / 80.00 | 0.80 / 0.70 / 0.40 |" in md
    assert "| **mean** |" in md and "another build of the C core" in md


def test_chunked_scoring_equals_the_whole_scoring():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(1000, 4))
    b = a + 0.3 * rng.normal(size=(1000, 4))
    b[5] = np.nan
    m = rng.uniform(size=1000) > 0.3
    sc = scoring.Scorer()
    for k in range(0, 1000, 300):
        sc.add(a[k:k + 300], b[k:k + 300], m[k:k + 300])
    whole = scoring.orientation_errors(a, b, m)
    for k, v in sc.result().items():
        assert v == pytest.approx(whole[k], rel=1e-12, abs=1e-12), k


def _truth_log(path, n=20):
    rows = [HEADER + ",qw,qx,qy,qz"] + [f"{k * 0.01:.2f},0,0,0,0,0,9.8,20,0,-40,1,0,0,0"
                                        for k in range(n)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_motion_groups_of_broad_names_and_others():
    from host.tools import evaluate

    assert evaluate.motion_group("01_undisturbed_slow_rotation_A.csv.gz") == "slow rotation"
    assert evaluate.motion_group("15_undisturbed_fast_translation_A.csv.gz") == "translation"
    assert evaluate.motion_group("26_disturbed_phone_vibration_A.csv.gz") == "tapping and vibration"
    assert evaluate.motion_group("33_disturbed_attached_magnet_2cm.csv.gz") == "magnets"
    assert evaluate.motion_group("walk.csv") == "walk"        # no group: a group of its own


def test_cross_validation_chooses_the_set_without_the_held_out_group(tmp_path, monkeypatch):
    """Candidate 0.05 is best on slow rotation only, 0.1 is the same everywhere: chosen on all
    trials 0.1 wins; without translation (or fast rotation) 0.05 wins, and the held-out mean
    shows what that choice costs on the group it never saw."""
    from host.tools import evaluate
    from host.tools import replay

    files = [_truth_log(tmp_path / n) for n in ("01_slow_rotation.csv", "06_fast_rotation.csv",
                                                "10_slow_translation.csv")]
    table = {"0.05": {"01": 0.5, "06": 3.0, "10": 3.0}, "0.1": {"01": 2.0, "06": 2.0, "10": 2.0}}
    seen = []

    def fake_replay(path, config=None, estimator=None, baseline=None, baseline_settings=None,
                    clip_gyro_rad_s=None):
        trial = Path(path).name[:2]
        if baseline is not None:
            return {"orientation_error": {"total_deg": {"vqf": 1.5, "madgwick": 4.0}[baseline]}}
        value = [ln for ln in Path(config).read_text().splitlines()
                 if ln.startswith("mag_norm_tol")][0].split("=")[1].split("#")[0].strip()
        seen.append((estimator, value, trial))
        return {"orientation_error": {"total_deg": table[value][trial]}}

    monkeypatch.setattr(replay, "replay", fake_replay)
    res = evaluate.cross_validate(files, None, evaluate.parse_vary(["fusion.mag_norm_tol=0.05,0.1"]),
                           stream=open(os.devnull, "w"))
    assert len(seen) == 6 and {s[0] for s in seen} == {"qkf"}
    assert res["chosen_on_all"] == "mag_norm_tol=0.1"
    g = {r["group"]: r for r in res["groups"]}
    assert g["slow rotation"]["chosen_held_out"] == "mag_norm_tol=0.1"
    assert g["slow rotation"]["held_out_deg"] == g["slow rotation"]["in_group_deg"] == 2.0
    for name in ("fast rotation", "translation"):
        assert g[name]["chosen_held_out"] == "mag_norm_tol=0.05"
        assert g[name]["in_group_deg"] == 2.0 and g[name]["held_out_deg"] == 3.0
        assert g[name]["references_deg"] == {"vqf": 1.5, "madgwick": 4.0}
    assert res["mean_in_group_deg"] == 2.0
    assert res["mean_held_out_deg"] == pytest.approx((2.0 + 3.0 + 3.0) / 3)
    text = "\n".join(evaluate.cv_lines(res))
    assert "held-out mean" in text and "3.00 deg" in text and "1.33" in text


def test_cross_validate_cli_one_candidate_and_bad_flags(tmp_path):
    """Without --vary the config is the only candidate: held-out equals in-group. Mistakes are
    one line, exit status 2."""
    d = ROOT / "tests" / "data" / "broad"
    r = run_cli("evaluate", str(d), "--cross-validate", "--json")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["candidates"] == ["config"]
    assert {g["group"] for g in res["groups"]} == {"fast rotation", "magnets"}
    for g in res["groups"]:
        assert g["held_out_deg"] == g["in_group_deg"] > 0.0
    for args, needle in ((["--vary", "fusion.mag_norm_tol=0.1"], "needs --cross-validate"),
                         (["--cross-validate", "--vary", "fusion.nokey=1"], "no such key"),
                         (["--cross-validate", "--vary", "mag_norm_tol=1"], "TABLE.KEY"),
                         (["--cross-validate", "--vary", "fusion.mag_norm_tol=-1"],
                          "not a valid config")):
        r = run_cli("evaluate", str(d), *args)
        assert r.returncode == 2 and needle in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_replay_learns_a_clipped_gyros_range_from_its_flat_tops():
    """BROAD's excerpt 08 reads up to about 1,300 deg/s once per extreme: no range to learn, no
    clip check; read as a 250 deg/s gyro would, its flat tops give the range."""
    import math

    from host.tools import replay

    path = ROOT / "tests" / "data" / "broad" / "08_undisturbed_fast_rotation_with_breaks_A_excerpt.csv.gz"
    plain = replay.replay(path)
    assert plain["gyro_range"]["rad_s"] is None and plain["gyro_clipped_at_rad_s"] is None
    clipped = replay.replay(path, clip_gyro_rad_s=math.radians(250.0))
    assert clipped["gyro_range"]["rad_s"] == pytest.approx(math.radians(250.0), rel=1e-6)
    assert clipped["gyro_range"]["samples_at_it"] > 100
    assert (clipped["orientation_error"]["total_deg"]
            > 5.0 * plain["orientation_error"]["total_deg"])      # clipping costs, visibly
    r = run_cli("evaluate", str(path), "--methods", "qkf", "--clip-gyro-dps", "250")
    assert r.returncode == 0 and "clipped at 250 deg/s" in r.stdout, r.stderr
    r = run_cli("evaluate", str(path), "--methods", "qkf", "--clip-gyro-dps", "0")
    assert r.returncode == 2 and "must be > 0" in r.stderr
