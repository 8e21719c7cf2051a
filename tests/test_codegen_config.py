"""codegen.config: every bad-config case exits 2 with the dotted key in a one-line message and
leaves the existing headers untouched; the helpers; unknown top-level tables are ignored."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomlkit

from codegen import config
from codegen.__main__ import main
from codegen.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "codegen" / "robot.toml"
GENERATED = ROOT / "firmware" / "generated"


def variant(tmp_path: Path, edit, name: str = "robot.toml") -> Path:
    doc = tomlkit.parse(DEFAULT.read_text())
    edit(doc)
    p = tmp_path / name
    p.write_text(tomlkit.dumps(doc))
    return p


def setitem(path: str, value):
    """Edit function: set the dotted path (list indices as ints) to value."""
    parts = path.split("/")

    def edit(doc):
        node = doc
        for key in parts[:-1]:
            node = node[int(key)] if key.isdigit() else node[key]
        last = parts[-1]
        node[int(last) if last.isdigit() else last] = value
    return edit


def delitem(path: str):
    parts = path.split("/")

    def edit(doc):
        node = doc
        for key in parts[:-1]:
            node = node[key]
        del node[parts[-1]]
    return edit


def _segments(n):
    def edit(doc):
        arr = tomlkit.array()
        for _ in range(n):
            arr.append({"line_m": 0.1})
        doc["trajectories"]["square"]["segments"] = arr
    return edit


def _seg(table: str, index: int, seg: dict):
    def edit(doc):
        doc["trajectories"][table]["segments"][index] = seg
    return edit


BAD = [
    # (id, edit, key expected in the message, fragment of the problem)
    ("missing-key", delitem("lqr/q_diag"), "lqr.q_diag", "missing"),
    ("missing-table", delitem("klancar"), "klancar", "missing"),
    ("wrong-type-str", setitem("robot/wheel_base_m", "0.4"), "robot.wheel_base_m", "number"),
    ("wrong-type-bool", setitem("klancar/g", True), "klancar.g", "number"),
    ("wrong-type-table", setitem("lqr/v_r_m_s", {"a": 1}), "lqr.v_r_m_s", "number"),
    ("int-as-float", setitem("robot/encoder_ppr", 1200.0), "robot.encoder_ppr", "integer"),
    ("q-diag-length", setitem("lqr/q_diag", [1.0, 50.0]), "lqr.q_diag", "must have 3 entries"),
    ("q-not-psd", setitem("lqr/q_diag/1", -1.0), "lqr.q_diag[1]", "positive semi-definite"),
    ("r-not-pd", setitem("lqr/r_diag/0", 0.0), "lqr.r_diag[0]", "positive definite"),
    ("nan", setitem("lqr/v_r_m_s", float("nan")), "lqr.v_r_m_s", "finite"),
    ("negative-variance", setitem("yaw_kf/q", -0.01), "yaw_kf.q", "negative"),
    ("zero-meas-variance", setitem("yaw_kf/r", 0.0), "yaw_kf.r", "> 0"),
    ("negative-tilt-r", setitem("tilt_kf/r_diag/1", -0.01), "tilt_kf.r_diag[1]", "negative"),
    ("negative-p0", setitem("accel_kf/p0_diag/2", -1.0), "accel_kf.p0_diag[2]", "negative"),
    ("bad-mode", setitem("yaw_kf/mode", "fast"), "yaw_kf.mode", "must be one of"),
    ("steady-without-q", setitem("yaw_kf/q", 0.0), "yaw_kf.q", "steady"),
    ("tilt-reject-negative", setitem("tilt_kf/accel_reject_m_s2", -0.1),
     "tilt_kf.accel_reject_m_s2", ">= 0"),
    ("tilt-reject-missing", delitem("tilt_kf/accel_reject_m_s2"),
     "tilt_kf.accel_reject_m_s2", "missing"),
    ("tilt-recovery-zero", setitem("tilt_kf/accel_recovery_s", 0.0),
     "tilt_kf.accel_recovery_s", "> 0"),
    ("tilt-recovery-missing", delitem("tilt_kf/accel_recovery_s"),
     "tilt_kf.accel_recovery_s", "missing"),
    ("zvu-zero", setitem("accel_kf/zvu_buffer", 0), "accel_kf.zvu_buffer", ">= 1"),
    ("zvu-too-big", setitem("accel_kf/zvu_buffer", 33), "accel_kf.zvu_buffer", "<= 32"),
    ("dt-zero", setitem("rates/imu_dt_s", 0.0), "rates.imu_dt_s", "> 0"),
    ("dt-negative", setitem("rates/control_dt_s", -0.1), "rates.control_dt_s", "> 0"),
    ("not-multiple", setitem("rates/control_dt_s", 0.03), "rates.control_dt_s", "integer multiple"),
    ("faster-than-imu", setitem("rates/control_dt_s", 0.01), "rates.control_dt_s",
     "integer multiple"),
    ("uncontrollable", lambda d: (setitem("lqr/v_r_m_s", 0.0)(d),
                                  setitem("lqr/w_r_rad_s", 0.0)(d)),
     "lqr.v_r_m_s", "not controllable"),
    ("unstable-lqr", setitem("lqr/q_diag", [0.0, 0.0, 0.0]), "lqr.q_diag", "not stable"),
    ("unknown-key", setitem("lqr/qdiag", [1.0, 1.0, 1.0]), "lqr.qdiag", "unknown key"),
    ("line-zero", _seg("l-curves", 0, {"line_m": 0.0}),
     "trajectories.l-curves.segments[0].line_m", "> 0"),
    ("line-negative", _seg("l-curves", 2, {"line_m": -1.0}),
     "trajectories.l-curves.segments[2].line_m", "> 0"),
    ("arc-zero", _seg("s-curve", 0, {"arc_s": 0.0, "w_rad_s": 0.1}),
     "trajectories.s-curve.segments[0].arc_s", "> 0"),
    ("arc-without-w", _seg("s-curve", 1, {"arc_s": 3.0}),
     "trajectories.s-curve.segments[1].w_rad_s", "missing"),
    ("unknown-segment-key", _seg("l-curves", 0, {"speed": 1.0}),
     "trajectories.l-curves.segments[0].speed", "unknown segment key"),
    ("two-kinds", _seg("l-curves", 0, {"line_m": 1.0, "turn_rad": 1.0}),
     "trajectories.l-curves.segments[0]", "exactly one of"),
    ("segment-not-table", _seg("l-curves", 0, 3.0),
     "trajectories.l-curves.segments[0]", "inline table"),
    ("too-many-segments", _segments(33), "trajectories.square.segments", "at most 32"),
    ("v-too-fast", setitem("trajectories/square/v_m_s", 0.5), "trajectories.square.v_m_s",
     "v_max"),
    ("v-zero", setitem("trajectories/square/v_m_s", 0.0), "trajectories.square.v_m_s",
     "non-zero"),
    ("w-too-fast", _seg("s-curve", 0, {"arc_s": 3.0, "w_rad_s": -0.9}),
     "trajectories.s-curve.segments[0].w_rad_s", "w_max"),
    ("only-turns", setitem("trajectories/square/segments", [{"turn_rad": 1.0}]),
     "trajectories.square.segments", "at least one line_m or arc_s"),
    ("start-length", setitem("trajectories/square/start", [0.0, 0.0]),
     "trajectories.square.start", "must have 3 entries"),
    ("soft-iron-asym", setitem("calibration/mag_soft_iron_inv",
                               [[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
     "calibration.mag_soft_iron_inv", "symmetric"),
    ("soft-iron-not-pd", setitem("calibration/mag_soft_iron_inv",
                                 [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]),
     "calibration.mag_soft_iron_inv", "positive definite"),
    ("soft-iron-shape", setitem("calibration/mag_soft_iron_inv", [[1.0, 0.0], [0.0, 1.0]]),
     "calibration.mag_soft_iron_inv", "3 entries"),
    ("old-soft-iron-key", lambda d: d["calibration"].add("mag_soft_iron", [1.0]),
     "calibration.mag_soft_iron", "unknown key"),
    ("quadrature", setitem("robot/encoder_quadrature", 3), "robot.encoder_quadrature",
     "1, 2 or 4"),
    ("default-trajectory", setitem("firmware/default_trajectory", "circle"),
     "firmware.default_trajectory", "not a trajectory"),
    ("default-feedback-truth", setitem("firmware/default_feedback", "truth"),
     "firmware.default_feedback", "only in simulation"),
    ("default-controller", setitem("firmware/default_controller", "pid"),
     "firmware.default_controller", "must be one of"),
]


@pytest.fixture()
def headers(tmp_path):
    """A copy of the committed headers and their bytes, to prove a failure overwrites nothing."""
    out = tmp_path / "gen"
    shutil.copytree(GENERATED, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    return out, before


@pytest.mark.parametrize("case,edit,key,problem", BAD, ids=[b[0] for b in BAD])
def test_bad_config_exits_2_naming_the_key(tmp_path, headers, capsys, case, edit, key, problem):
    out, before = headers
    cfg = variant(tmp_path, edit)
    rc = main(["--config", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {key}: "), err
    assert problem in lines[0], err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("case,edit,key,problem", BAD[:6], ids=[b[0] for b in BAD[:6]])
def test_bad_config_json_and_check_also_exit_2(tmp_path, capsys, case, edit, key, problem):
    cfg = variant(tmp_path, edit)
    for flag in ("--json", "--check"):
        assert main(["--config", str(cfg), flag]) == 2
        assert capsys.readouterr().err.startswith(f"error: {key}: ")


def test_toml_syntax_error_names_the_file(tmp_path, headers, capsys):
    out, before = headers
    p = tmp_path / "broken.toml"
    p.write_text(DEFAULT.read_text().replace("[lqr]", "[lqr", 1))
    assert main(["--config", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {p}: invalid TOML") and err.count("\n") == 1
    assert {q.name: q.read_bytes() for q in out.iterdir()} == before


def test_missing_config_file(tmp_path, capsys):
    assert main(["--config", str(tmp_path / "nope.toml")]) == 2
    assert "cannot read config" in capsys.readouterr().err


def test_subprocess_no_traceback(tmp_path):
    cfg = variant(tmp_path, setitem("lqr/q_diag", [1.0]))
    r = subprocess.run([sys.executable, "-m", "codegen", "--config", str(cfg), "--json"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr == "error: lqr.q_diag: must have 3 entries, got 1\n"


def test_unknown_top_level_tables_are_ignored_but_kept(tmp_path):
    def edit(doc):
        t = tomlkit.table()
        t["anything"] = "goes"
        t["nested"] = {"x": [1, "a"]}
        doc["zzz_future"] = t
    cfg = config.load_config(variant(tmp_path, edit))
    assert cfg.tables["zzz_future"]["anything"] == "goes"
    assert cfg.lqr.q_diag == (1.0, 50.0, 0.0)


def test_shipped_config_loads_with_thesis_defaults():
    cfg = config.load_config()
    assert cfg.rates.decimation == 5
    assert cfg.robot.counts_per_rev == 4800
    assert cfg.lqr.q_diag == (1.0, 50.0, 0.0) and cfg.lqr.r_diag == (1.0, 1.0)
    assert (cfg.klancar.zeta, cfg.klancar.g) == (0.6, 40.0)
    assert (cfg.yaw_kf.q, cfg.yaw_kf.r) == (0.01, 0.025)
    # the [trajectories.*] tables in file order: the thesis's three first, then issue 11's and
    # 6.2's experiment (read from the TOML itself, so a trajectory added to the config is counted)
    names = list(config.load_toml(DEFAULT)[0]["trajectories"])
    assert names[:3] == ["l-curves", "square", "s-curve"]
    assert {"figure-eight", "s-curve-fast", "l-curves-exp"} <= set(names)
    assert [t.name for t in cfg.trajectories] == names
    assert [t.ident for t in cfg.trajectories] == [n.upper().replace("-", "_") for n in names]
    # the boot hash is the first 16 hex digits of the full sha256, and the committed headers
    # carry this very config's (a config edited without `make generate` fails here too)
    assert re.fullmatch(r"[0-9a-f]{64}", cfg.sha256) and cfg.input_hash == cfg.sha256[:16]
    info = (ROOT / "firmware" / "generated" / "design_info.h").read_text()
    assert f'#define DESIGN_INPUT_HASH "{cfg.input_hash}"' in info
    assert f"#define DESIGN_INPUT_HASH_U32 0x{cfg.input_hash[:8]}u" in info
    # The hash is of the canonical design tables (tests/test_design_hash.py), not the bytes: a
    # trailing newline keeps it, a changed firmware value changes it.
    raw = DEFAULT.read_bytes()
    data, _ = config.load_toml(DEFAULT)
    assert config.parse_config(data, raw=raw + b"\n").input_hash == cfg.input_hash
    data["lqr"] = dict(data["lqr"], v_r_m_s=0.2)
    assert config.parse_config(data, raw=raw).input_hash != cfg.input_hash


def test_optional_lqr_keys_default_to_the_dataclass_fields(tmp_path):
    """The [lqr] schedule keys are optional; left out, each is LqrCfg's own field default (the
    one place the defaults are written), and given, each is read (the shipped values differ
    from the defaults, so a reader that ignored the key would fail)."""
    import dataclasses

    defaults = {f.name: f.default for f in dataclasses.fields(config.LqrCfg)
                if f.default is not dataclasses.MISSING}
    assert set(defaults) == {k for k in config.load_toml(DEFAULT)[0]["lqr"] if k.startswith("schedule")}

    def drop(doc):
        for k in defaults:
            del doc["lqr"][k]
    bare = config.load_config(variant(tmp_path, drop)).lqr
    assert {k: getattr(bare, k) for k in defaults} == defaults
    shipped = config.load_config().lqr
    toml_lqr = config.load_toml(DEFAULT)[0]["lqr"]
    assert {k: getattr(shipped, k) for k in defaults} == {k: toml_lqr[k] for k in defaults}
    assert any(toml_lqr[k] != v for k, v in defaults.items())


def test_trajectory_name_clash_in_c(tmp_path):
    def edit(doc):
        doc["trajectories"]["s_curve"] = doc["trajectories"]["s-curve"]
    with pytest.raises(ConfigError) as ei:
        config.load_config(variant(tmp_path, edit))
    assert ei.value.key == "trajectories.s_curve" and "clashes" in ei.value.problem


# ------------------------------------------------------------------------- helpers for others

def test_helpers_report_dotted_keys():
    t = {"dt_s": 0.0, "n": 3.5, "flag": 1, "name": 3, "v": [1.0, "x"], "m": [[1.0], [2.0]],
         "sub": 5}
    with pytest.raises(ConfigError, match=r"^sim\.dt_s: must be > 0"):
        config.require_number(t, "dt_s", "sim", exclusive_minimum=0.0)
    with pytest.raises(ConfigError, match=r"^sim\.missing: missing key"):
        config.require_number(t, "missing", "sim")
    with pytest.raises(ConfigError, match=r"^sim\.n: must be an integer"):
        config.require_int(t, "n", "sim")
    with pytest.raises(ConfigError, match=r"^sim\.flag: must be true or false"):
        config.require_bool(t, "flag", "sim")
    with pytest.raises(ConfigError, match=r"^sim\.name: must be a string"):
        config.require_string(t, "name", "sim")
    with pytest.raises(ConfigError, match=r"^sim\.v\[1\]: must be a number"):
        config.require_number_list(t, "v", "sim")
    with pytest.raises(ConfigError, match=r"^sim\.m\[0\]: must have 2 entries"):
        config.require_matrix(t, "m", "sim", 2, 2)
    with pytest.raises(ConfigError, match=r"^sim\.sub: must be a table"):
        config.require_table(t, "sub", "sim")
    with pytest.raises(ConfigError, match=r"^sim\.flag: unknown key"):
        config.reject_unknown({"dt_s": 1.0, "flag": 1}, ("dt_s",), "sim")
    assert config.require_number({"x": 2}, "x", "a", minimum=2) == 2.0
    assert config.require_number_list({"x": [1, 2.5]}, "x", "a", length=2) == (1.0, 2.5)
    assert config.require_string({"s": "b"}, "s", "a", choices=("a", "b")) == "b"
    assert config.dotted("", "robot") == "robot" and config.dotted("a.b", 3) == "a.b[3]"


def test_read_tables_gives_a_copy_and_reads_an_edited_file_again(tmp_path):
    """load_toml keeps the parsed file by its bytes: a caller's changes never reach the next
    caller, and a file edited in place is parsed again."""
    p = tmp_path / "robot.toml"
    shutil.copy(config.DEFAULT_CONFIG, p)
    first = config.read_tables(p)
    first["robot"]["wheel_base_m"] = -1.0
    assert config.read_tables(p)["robot"]["wheel_base_m"] > 0.0
    doc = tomlkit.parse(p.read_text())
    doc["robot"]["wheel_base_m"] = 0.123
    p.write_text(tomlkit.dumps(doc))
    assert config.read_tables(p)["robot"]["wheel_base_m"] == 0.123
    assert config.load_config(p).robot.wheel_base_m == 0.123
