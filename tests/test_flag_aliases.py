"""#12 item 11: one name per concept across the subcommands, the old spellings kept as aliases
that still work (both spellings are run here and must give the same result)."""
from __future__ import annotations

import io
import json
import shutil
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from codegen.__main__ import main as codegen_main
from host.__main__ import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "codegen" / "robot.toml"
DATA = ROOT / "tests" / "data"


def run(argv, tool=main):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            rc = tool(argv)
        except SystemExit as exc:          # argparse
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("command", ["simulate", "pil", "twin", "sweep", "monitor"])
def test_scenario_and_trajectory_are_one_flag(command):
    extra = {"monitor": ["--port", "loop://"], "sweep": ["--out", "x"]}.get(command, [])
    for flag in ("--scenario", "--trajectory"):
        ns = build_parser(command).parse_args([command, *extra, flag, "square"])
        assert ns.scenario == "square"


def test_simulate_trajectory_alias_gives_the_same_run():
    a = run(["simulate", "--scenario", "square", "--seed", "2", "--json"])
    b = run(["simulate", "--trajectory", "square", "--seed", "2", "--json"])
    assert a[0] == b[0] == 0
    ja, jb = json.loads(a[1]), json.loads(b[1])
    for j in (ja, jb):                     # the run's own wall time
        j.pop("wall_s"), j.pop("realtime_factor")
    assert ja["scenario"] == "square" and ja == jb


@pytest.mark.parametrize("argv", [
    ["simulate", "--feedback", "gps"],
    ["pil", "--feedback", "gps", "--port", "loop://"],
    ["sweep", "--feedback", "gps", "--out", "/nonexistent/x"],
    ["monitor", "--port", "/dev/ttyNOPE9", "--feedback", "gps"],      # refused before the port
])
def test_feedback_is_validated_in_one_place(argv):
    rc, out, err = run(argv)
    assert rc == 2
    assert err.strip() == ("error: unknown feedback 'gps': choose one of "
                           "odometry, gm, agm, truth, ekf")


def test_monitor_refuses_an_unknown_trajectory_before_the_port_opens():
    rc, _, err = run(["monitor", "--port", "/dev/ttyNOPE9", "--trajectory", "nope"])
    assert rc == 2 and "nope" in err and "ttyNOPE9" not in err


def test_calibrate_turn_rate_and_old_w_are_one_flag():
    for flag in ("--turn-rate", "--w"):
        ns = build_parser("calibrate").parse_args(["calibrate", "mag", "--csv", "x.csv", flag,
                                                   "0.3"])
        assert ns.turn_rate == 0.3
    rc, _, err = run(["calibrate", "mag", "--csv", str(DATA / "mag_spin.csv"), "--w", "0"])
    assert rc == 2 and "--turn-rate must be a non-zero turn rate" in err


def test_both_calibrate_entry_points_default_to_auto_and_agree():
    for name in ("mag_spin.csv", "mag_tumble.csv"):      # a flat spin and a 3-D tumble
        rc1, out1, _ = run(["calibrate-mag", str(DATA / name), "--json"], codegen_main)
        rc2, out2, _ = run(["calibrate", "mag", "--csv", str(DATA / name), "--json"])
        assert rc1 == rc2 == 0
        a, b = json.loads(out1), json.loads(out2)
        assert a["method"] == b["method"] == ("minmax-xy" if "spin" in name else "ellipsoid")
        assert a["hard_iron"] == pytest.approx(b["hard_iron"])
        assert sum(a["soft_iron_inv"], []) == pytest.approx(sum(b["soft_iron_inv"], []))
    assert build_parser("calibrate").parse_args(["calibrate", "mag"]).method == "auto"


@pytest.mark.parametrize("form", ["file", "config"])
def test_write_config_means_the_same_in_codegen_and_host(tmp_path, form):
    """--write-config FILE writes FILE; bare --write-config writes the --config file."""
    csv = DATA / "gyro_still.csv"
    results = {}
    for tool in ("codegen", "host"):
        target = tmp_path / f"{tool}.toml"
        shutil.copy(CONFIG, target)
        if tool == "codegen":
            argv = ["calibrate-gyro", str(csv)] + (["--write-config", str(target)] if form == "file"
                                                  else ["--config", str(target), "--write-config"])
            rc, _, _ = run(argv, codegen_main)
        else:
            argv = ["calibrate", "gyro", "--csv", str(csv)] + (
                ["--write-config", str(target)] if form == "file"
                else ["--write-config", "--config", str(target)])
            rc, _, _ = run(argv)
        assert rc == 0
        results[tool] = target.read_text()
    assert results["codegen"] == results["host"] != CONFIG.read_text()
