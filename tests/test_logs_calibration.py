"""`calibrate mag|gyro|accel --port` keeps the raw samples it fitted beside the config
(calib-YYYYMMDD-HHMMSS-KIND.csv + .json sidecar), and refitting that file with `host calibrate
KIND --csv` or `codegen calibrate-KIND` gives the same fit (#12 item 9)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from codegen.__main__ import main as codegen_main
from host.__main__ import main
from host.link.fake_firmware import FakeFirmware, SpinPlant
from host.link.logfile import CALIB_COLUMNS, read_csv, sidecar_path

from cli_helpers import copy_config, run_json

pytestmark = pytest.mark.socket     # the fake firmware over TCP
NAME = re.compile(r"calib-\d{8}-\d{6}-(mag|gyro|accel)\.csv")


def _codegen_json(argv, capsys) -> dict:
    assert codegen_main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_mag_samples_are_kept_and_refit_to_the_same_result(tmp_path, capsys):
    cfg = copy_config(tmp_path)
    with FakeFirmware("stream", tick_s=0.0005, plant=SpinPlant(seed=5)) as fw:
        res = run_json(["calibrate", "mag", "--port", fw.url, "--duration", "20", "--w", "0.7",
                        "--config", str(cfg)], capsys)
    saved = Path(res["raw_samples"])
    assert saved.parent == tmp_path and NAME.fullmatch(saved.name).group(1) == "mag"
    assert saved.read_text().splitlines()[0] == ",".join(CALIB_COLUMNS)   # plain CSV
    d = read_csv(saved)
    assert len(d["mx"]) == res["n_points"] and np.all(np.diff(d["tick"]) > 0)
    side = json.loads(sidecar_path(saved).read_text())
    assert side["kind"] == "mag" and side["rows"] == res["n_points"]
    assert side["method"] == "auto" and side["turn_rate_rad_s"] == 0.7 and side["source"] == fw.url
    assert side["columns"]["mx"] == "uT" and side["config"]["path"] == str(cfg.resolve())
    again = run_json(["calibrate", "mag", "--csv", str(saved), "--config", str(cfg)], capsys)
    for k in ("method", "n_points", "hard_iron", "soft_iron_inv", "field_strength",
              "residual_rms"):
        assert again[k] == res[k], k
    # codegen's own fit of the same file: min/max is what auto chose for a flat spin (x, y)
    cg = _codegen_json(["calibrate-mag", str(saved), "--method", "minmax"], capsys)
    assert cg["n_points"] == res["n_points"]
    assert cg["hard_iron"][:2] == pytest.approx(res["hard_iron"][:2], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("kind, key", [("gyro", "gyro_offset_rad_s"),
                                       ("accel", "accel_offset_m_s2")])
def test_still_samples_are_kept_and_refit_to_the_same_offset(tmp_path, capsys, kind, key):
    cfg = copy_config(tmp_path)
    with FakeFirmware("stream", tick_s=0.0005, plant=SpinPlant(seed=2)) as fw:
        res = run_json(["calibrate", kind, "--port", fw.url, "--duration", "1.0",
                        "--config", str(cfg)], capsys)
    saved = Path(res["raw_samples"])
    assert saved.parent == tmp_path and NAME.fullmatch(saved.name).group(1) == kind
    again = run_json(["calibrate", kind, "--csv", str(saved), "--config", str(cfg)], capsys)
    assert again[key] == res[key] and again["n_samples"] == res["n_samples"]
    cg = _codegen_json([f"calibrate-{kind}", str(saved), "--config", str(cfg)], capsys)
    assert cg[key] == pytest.approx(res[key], rel=1e-12, abs=1e-15)
    assert cg["n_samples"] == res["n_samples"]


def test_save_raw_puts_the_samples_where_asked_and_a_bad_folder_only_warns(tmp_path, capsys):
    cfg = copy_config(tmp_path)
    out = tmp_path / "mine.csv"
    with FakeFirmware("stream", tick_s=0.0005) as fw:
        res = run_json(["calibrate", "gyro", "--port", fw.url, "--duration", "0.5",
                        "--config", str(cfg), "--save-raw", str(out)], capsys)
        assert res["raw_samples"] == str(out) and out.is_file()
        assert main(["calibrate", "gyro", "--port", fw.url, "--duration", "0.5",
                     "--config", str(cfg), "--save-raw", str(tmp_path / "no" / "x.csv")]) == 0
    captured = capsys.readouterr()
    assert "warning: the raw samples were not saved" in captured.err
    assert "Traceback" not in captured.err
