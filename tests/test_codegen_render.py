"""codegen.render and the CLI: float32 literals round-trip (in Python and through gcc), headers
are byte-identical when rendered twice and equal to the committed ones, they compile with
gcc -std=c99 -Wall -Wextra -Werror using every macro, carry the banner, and a failure
overwrites nothing; the --json schema; trajectory normalisation."""
from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
from codegen.tomlcompat import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import codegen
from codegen import render
from codegen.__main__ import main
from codegen.config import SegmentCfg, TrajectoryCfg, load_config
from codegen.design import build_design, design_json
from codegen.trajectories import normalise

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "firmware" / "generated"
CORE_INC = ROOT / "firmware" / "core" / "include"
OWN = ("robot_params.h", "lqr_gain.h", "klancar_params.h", "kalman_gains.h", "calibration.h",
       "trajectories.h", "design_info.h")
GCC = shutil.which("gcc")


@pytest.fixture(scope="module")
def design():
    return build_design(load_config())


@pytest.fixture(scope="module")
def texts(design):
    return render.render_all(design)


# ------------------------------------------------------------------------ float formatting

def _bits(x) -> int:
    return struct.unpack("<I", struct.pack("<f", np.float32(x)))[0]


@settings(max_examples=2000, deadline=None)
@given(st.floats(width=32, allow_nan=False, allow_infinity=False))
def test_fmt_f32_round_trips(x):
    s = render.fmt_f32(x)
    assert s.endswith("f") and ("." in s or "e" in s), s
    assert _bits(float(s[:-1])) == _bits(x)


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-3e38, max_value=3e38))
def test_fmt_f32_of_doubles_is_their_float32(x):
    s = render.fmt_f32(x)
    assert _bits(float(s[:-1])) == _bits(np.float32(x))
    assert len(s) <= len("%.9g" % float(np.float32(x))) + 3      # never longer than %.9g (+".0f")


@pytest.mark.parametrize("x,want", [(1, "1.0f"), (0.0, "0.0f"), (-0.0, "-0.0f"), (0.1, "0.1f"),
                                    (4800, "4800.0f"), (0.02, "0.02f"), (-2.5e-7, "-2.5e-07f"),
                                    (1e20, "1e+20f"), (7.0710678118654755, "7.071068f")])
def test_fmt_f32_examples(x, want):
    assert render.fmt_f32(x) == want


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), 1e39])
def test_fmt_f32_refuses_unrepresentable(bad):
    with pytest.raises(ValueError):
        render.fmt_f32(bad)


@pytest.mark.skipif(GCC is None, reason="needs gcc")
def test_fmt_f32_round_trips_through_gcc(tmp_path):
    rng = np.random.default_rng(11)
    vals = np.concatenate([
        rng.standard_normal(300) * 10.0 ** rng.integers(-40, 38, 300),
        [np.finfo(np.float32).max, -np.finfo(np.float32).max, np.finfo(np.float32).tiny,
         1.4e-45, 16777217.0, 0.1, 1.0 / 3.0, 2.0 / 3.0, 1e-7],
    ]).astype(np.float32)
    vals = vals[np.isfinite(vals)]
    src = tmp_path / "rt.c"
    src.write_text(
        "#include <stdio.h>\n#include <string.h>\n#include <stdint.h>\n"
        "static const float v[] = {" + ", ".join(render.fmt_f32(x) for x in vals) + "};\n"
        "int main(void) { size_t i; for (i = 0; i < sizeof v / sizeof v[0]; i++) {"
        " uint32_t b; memcpy(&b, &v[i], 4); printf(\"%08lx\\n\", (unsigned long)b); }"
        " return 0; }\n")
    exe = tmp_path / "rt"
    subprocess.run([GCC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
                    str(src), "-o", str(exe)], check=True)
    got = [int(line, 16) for line in subprocess.run([str(exe)], capture_output=True, text=True,
                                                    check=True).stdout.split()]
    assert got == [_bits(x) for x in vals]


# -------------------------------------------------------------------------------- headers

def test_committed_headers_are_up_to_date(texts):
    """The committed firmware/generated/*.h are exactly what the shipped config renders. If this
    fails after a config edit, run `python -m codegen` and commit the headers."""
    for name in OWN:
        assert (GENERATED / name).read_bytes() == texts[name].encode(), name


def test_regeneration_is_byte_identical(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["--out", str(a)]) == 0
    assert main(["--out", str(b)]) == 0
    for name in OWN:
        assert (a / name).read_bytes() == (b / name).read_bytes()
    # A second run into the same folder changes nothing and says so.
    capsys.readouterr()
    mtimes = {p.name: p.stat().st_mtime_ns for p in a.iterdir()}
    assert main(["--out", str(a)]) == 0
    out = capsys.readouterr().out
    assert out.count("unchanged") == len(render.render_all(build_design(load_config())))
    assert {p.name: p.stat().st_mtime_ns for p in a.iterdir()} == mtimes


def test_check_mode(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["--out", str(out)]) == 0
    assert main(["--check", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "lqr_gain.h").write_text("/* edited by hand */\n")
    capsys.readouterr()
    assert main(["--check", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "lqr_gain.h" in err and "out of date" in err
    assert (out / "lqr_gain.h").read_text() == "/* edited by hand */\n"       # wrote nothing
    (out / "design_info.h").unlink()
    assert main(["--check", "--out", str(out)]) == 1
    assert set(before) - {p.name for p in out.iterdir()} == {"design_info.h"}


def test_banner(texts, design):
    for name in OWN:
        first = texts[name].splitlines()[:2]
        banner = " ".join(first)
        assert first[0].startswith(f"/* {name}: generated by codegen {codegen.__version__} "
                                   f"from robot.toml (sha256 {design.input_hash})")
        assert f"with template {name}.j2" in banner and "do not edit" in banner
        assert not re.search(r"20\d\d-\d\d-\d\d|\d\d:\d\d:\d\d", texts[name]), name
        assert texts[name].endswith("\n")


def test_version_matches_pyproject():
    py = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert codegen.__version__ == py["project"]["version"]


def test_design_info(texts, design):
    t = texts["design_info.h"]
    assert f'#define DESIGN_INPUT_HASH "{design.input_hash}"' in t
    assert f"#define DESIGN_INPUT_HASH_U32 0x{design.input_hash[:8]}u" in t
    assert f'#define DESIGN_GENERATOR_VERSION "{codegen.__version__}"' in t


def test_render_failure_overwrites_nothing(tmp_path, monkeypatch, capsys):
    out = tmp_path / "gen"
    shutil.copytree(GENERATED, out)
    for p in out.iterdir():
        p.write_text("old\n")

    def boom(d):
        raise render.jinja2.TemplateError("late failure")
    # The last of the config headers fails: the earlier ones must not have been written.
    bad = render.RENDERERS[:-2] + (render.from_template("design_info.h", "design_info.h.j2",
                                                        boom),)
    monkeypatch.setattr(render, "RENDERERS", bad)
    monkeypatch.setattr(render.render_all, "__defaults__", (None, bad))
    with pytest.raises(render.jinja2.TemplateError):
        main(["--out", str(out)])
    assert all(p.read_text() == "old\n" for p in out.iterdir())


def test_strict_undefined(tmp_path):
    (tmp_path / "t.h.j2").write_text("{{ missing }}\n")
    env = render.make_env(tmp_path)
    with pytest.raises(render.jinja2.UndefinedError):
        env.get_template("t.h.j2").render()


def test_unwritable_out_dir_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["--out", str(blocker / "gen")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_header_values(texts, design):
    lqr_h = texts["lqr_gain.h"]
    assert "#define LQR_K_INIT {1.0f, 0.0f, 0.0f, 0.0f, 7.071068f, 1.1892071f}" in lqr_h
    assert "#define LQR_DISCRETE 0" in lqr_h
    k = texts["kalman_gains.h"]
    assert "#define YAW_KF_K_INIT {0.05869051f, -0.08677831f}" in k
    assert "#define YAW_KF_K_PREDICTOR_INIT {0.06042608f, -0.08677831f}" in k
    assert "#define ACCEL_KF_K_INIT {0.0f, 0.0f, 0.0f}" in k
    assert "ACCEL_KF_B_INIT" not in k and "#define ACCEL_KF_STEADY 0" in k
    assert "#define TILT_KF_ACCEL_REJECT_M_S2 0.5f" in k
    r = texts["robot_params.h"]
    assert "#define ROBOT_ENCODER_COUNTS_PER_REV 4800.0f" in r
    assert "#define RATE_CONTROL_DECIMATION 5" in r
    t = texts["trajectories.h"]
    n_traj = len(tomllib.loads((ROOT / "codegen" / "robot.toml").read_text())["trajectories"])
    assert f"#define TRAJ_COUNT {n_traj}" in t
    assert "#define FIRMWARE_DEFAULT_TRAJECTORY TRAJ_ID_L_CURVES" in t
    assert "#define FIRMWARE_DEFAULT_FEEDBACK 2" in t


# ----------------------------------------------------------------------- compile with gcc

_DEFINE = re.compile(r"^#define\s+(\w+)(\([^)]*\))?[ \t]*((?:.*\\\n)*.*)$", re.M)


def _macros(text: str) -> list[tuple[str, bool, str]]:
    out = []
    for m in _DEFINE.finditer(text):
        name, fn, value = m.group(1), m.group(2), m.group(3)
        if name.startswith("GENERATED_"):
            continue
        value = re.sub(r"/\*.*?\*/", "", value.replace("\\\n", " ")).strip()
        out.append((name, fn is not None, value))
    return out


def _c_use(name: str, fn: bool, value: str) -> str:
    if fn:                                          # TRAJ_LIST(X)
        return ("#define NAME_OF(ID, STR) STR,\n"
                f"const char *const traj_names[] = {{ {name}(NAME_OF) }};\n"
                "typedef char chk_traj_list[(sizeof traj_names / sizeof traj_names[0] == "
                "TRAJ_COUNT) ? 1 : -1];\n"
                "#define ID_OF(ID, STR) TRAJ_ID_##ID,\n"
                f"const int traj_ids[] = {{ {name}(ID_OF) }};\n")
    if value.startswith("{") and value[1:].lstrip().startswith("{"):
        return f"const traj_segment_t v_{name}[] = {name};\n"
    if value.startswith("{"):
        return f"const float v_{name}[] = {name};\n"
    if value.startswith('"'):
        return f"const char v_{name}[] = {name};\n"
    if value.endswith("u"):
        return f"const uint32_t v_{name} = {name};\n"
    if value.endswith("f"):
        return f"const float v_{name} = {name};\n"
    return f"const int v_{name} = {name};\n"


def _shape_checks(text_all: str) -> str:
    """Array lengths against the dimension macros, checked by the C compiler."""
    lines = []
    dims = {"A": ("N", "N"), "B": ("N", "P"), "C": ("M", "N"), "Q": ("N", "N"),
            "R": ("M", "M"), "P0": ("N", "N"), "K": ("N", "M"), "K_PREDICTOR": ("N", "M"),
            "P_SS": ("N", "N")}
    for f in ("YAW", "TILT", "ACCEL"):
        for mat, (r, c) in dims.items():
            name = f"{f}_KF_{mat}_INIT"
            if f"#define {name} " in text_all:
                lines.append(f"typedef char chk_{name}[(sizeof v_{name} / sizeof(float) == "
                             f"{f}_KF_{r} * {f}_KF_{c}) ? 1 : -1];")
    for name in re.findall(r"#define (TRAJ_(\w+)_SEGMENTS_INIT)", text_all):
        ident = name[1]
        lines.append(f"typedef char chk_{ident}[(sizeof v_{name[0]} / sizeof(traj_segment_t) == "
                     f"TRAJ_{ident}_N_SEGMENTS && TRAJ_{ident}_N_SEGMENTS <= TRAJ_MAX_SEGMENTS)"
                     " ? 1 : -1];")
    lines.append("typedef char chk_lqr[(sizeof v_LQR_K_INIT / sizeof(float) == 6) ? 1 : -1];")
    lines.append("typedef char chk_soft[(sizeof v_CAL_MAG_SOFT_IRON_INV_INIT / sizeof(float) "
                 "== 9) ? 1 : -1];")
    return "\n".join(lines) + "\n"


def _compile_all(out: Path, tmp_path: Path) -> dict[str, str]:
    """Compile a C file that includes every header (twice) and uses every macro, with the
    shape checks; run it and return its dump {name: hex bits}."""
    text_all = "".join((out / n).read_text() for n in OWN)
    macros = [m for n in OWN for m in _macros((out / n).read_text())]
    names = [m[0] for m in macros]
    assert len(names) == len(set(names))
    for must in ("ROBOT_WHEEL_BASE_M", "LQR_K_INIT", "KLANCAR_G", "YAW_KF_K_INIT",
                 "TILT_KF_P0_INIT", "ACCEL_KF_ZVU_BUFFER", "CAL_MAG_SOFT_IRON_INV_INIT",
                 "TRAJ_LIST", "FIRMWARE_DEFAULT_CONTROLLER", "DESIGN_INPUT_HASH_U32"):
        assert must in names
    src = ["#include <stdint.h>", "#include <stdio.h>", "#include <string.h>",
           '#include "trajectory.h"']
    src += [f'#include "{n}"' for n in OWN]
    src += [f'#include "{n}"' for n in OWN]          # include guards: twice is fine
    body = "".join(_c_use(*m) for m in macros)
    checks = _shape_checks(text_all)
    dump = ("static void dump(const char *name, const float *v, size_t n) {\n"
            "    size_t i; printf(\"%s\", name);\n"
            "    for (i = 0; i < n; i++) { uint32_t b; memcpy(&b, &v[i], 4);"
            " printf(\" %08lx\", (unsigned long)b); }\n    printf(\"\\n\");\n}\n"
            "int main(void) {\n"
            "    dump(\"LQR_K_INIT\", v_LQR_K_INIT, 6);\n"
            "    dump(\"YAW_KF_K_INIT\", v_YAW_KF_K_INIT, 2);\n"
            "    dump(\"TILT_KF_K_INIT\", v_TILT_KF_K_INIT, 8);\n"
            "    dump(\"TRAJ0\", &v_TRAJ_L_CURVES_SEGMENTS_INIT[0].turn_rad,"
            " 4 * TRAJ_L_CURVES_N_SEGMENTS);\n"
            "    printf(\"HASH %08lx\\n\", (unsigned long)v_DESIGN_INPUT_HASH_U32);\n"
            "    printf(\"IDS %d %d %d\\n\", traj_ids[0], traj_ids[1], traj_ids[2]);\n"
            "    return 0;\n}\n")
    c = tmp_path / "use_all.c"
    c.write_text("\n".join(src) + "\n" + body + checks + dump)
    exe = tmp_path / "use_all"
    r = subprocess.run([GCC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
                        "-pedantic", f"-I{out}", f"-I{CORE_INC}", str(c), "-o", str(exe)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr + c.read_text()
    return dict(line.split(" ", 1) for line in
                subprocess.run([str(exe)], capture_output=True, text=True,
                               check=True).stdout.splitlines())


def _hex(a) -> str:
    return " ".join("%08x" % _bits(x) for x in np.asarray(a, dtype=float).ravel())


@pytest.mark.skipif(GCC is None, reason="needs gcc")
def test_headers_compile_and_carry_the_design(tmp_path, design):
    out = tmp_path / "gen"
    assert main(["--out", str(out)]) == 0
    lines = _compile_all(out, tmp_path)
    assert lines["LQR_K_INIT"] == _hex(design.lqr.K)
    assert lines["YAW_KF_K_INIT"] == _hex(design.yaw_kf.K)
    assert lines["TILT_KF_K_INIT"] == _hex(design.tilt_kf.K)
    assert lines["TRAJ0"] == _hex(design.trajectories[0].segments)
    assert lines["HASH"] == design.input_hash[:8]
    assert lines["IDS"] == "0 1 2"


@pytest.mark.skipif(GCC is None, reason="needs gcc")
def test_variant_config_discrete_recursive_trailing_turn(tmp_path):
    text = (ROOT / "codegen" / "robot.toml").read_text()
    text = text.replace("discrete = false", "discrete = true", 1)
    text = text.replace('mode = "steady"', 'mode = "recursive"', 1)        # yaw_kf
    text = text.replace("    { line_m = 2.8 },\n]", "    { line_m = 2.8 },\n"
                        "    { turn_rad = 0.5 },\n    { turn_rad = 0.25 },\n]", 1)
    text = text.replace('default_controller = "lqr"', 'default_controller = "klancar"')
    cfg_path = tmp_path / "variant.toml"
    cfg_path.write_text(text)
    d = build_design(load_config(cfg_path))
    assert d.lqr.discrete and not d.yaw_kf.steady and d.tilt_kf.steady
    out = tmp_path / "gen"
    assert main(["--config", str(cfg_path), "--out", str(out)]) == 0
    h = {n: (out / n).read_text() for n in OWN}
    assert "#define LQR_DISCRETE 1" in h["lqr_gain.h"]
    assert "from variant.toml" in h["lqr_gain.h"]
    assert "#define YAW_KF_STEADY 0" in h["kalman_gains.h"]
    assert "#define TILT_KF_STEADY 1" in h["kalman_gains.h"]
    assert "#define FIRMWARE_DEFAULT_CONTROLLER 1" in h["trajectories.h"]
    assert "#define TRAJ_L_CURVES_N_SEGMENTS 4" in h["trajectories.h"]
    assert "{0.75f, 0.0f, 0.0f, 0.0f}" in h["trajectories.h"]
    lines = _compile_all(out, tmp_path)
    assert lines["LQR_K_INIT"] == _hex(d.lqr.K)
    assert lines["TRAJ0"] == _hex(d.trajectories[0].segments)
    assert abs(d.lqr.E).max() < 1.0


@pytest.mark.skipif(GCC is None, reason="needs gcc")
def test_compile_check_can_fail(tmp_path):
    """The shape checks of the compile test are real: a wrong size does not compile."""
    c = tmp_path / "bad.c"
    c.write_text("const float v[] = {1.0f, 2.0f};\n"
                 "typedef char chk[(sizeof v / sizeof(float) == 3) ? 1 : -1];\n")
    r = subprocess.run([GCC, "-std=c99", "-Wall", "-Werror", "-c", str(c), "-o",
                        str(tmp_path / "bad.o")], capture_output=True, text=True)
    assert r.returncode != 0


# ------------------------------------------------------------------------------------ JSON

def test_json_schema(capsys, design):
    assert main(["--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    for key in ("lqr", "yaw_kf", "tilt_kf", "accel_kf", "klancar", "calibration",
                "trajectories", "input_hash"):
        assert key in j
    assert np.shape(j["lqr"]["K"]) == (2, 3)
    assert np.shape(j["lqr"]["S"]) == (3, 3)
    assert len(j["lqr"]["E"]) == 3
    assert j["lqr"]["convention"] == "u = u_r + K e, e = R(phi)^T (p_r - p)"
    np.testing.assert_allclose(j["yaw_kf"]["K"], [0.05869, -0.08678], atol=1e-5)
    np.testing.assert_allclose(j["yaw_kf"]["K_predictor"], [0.0604, -0.0868], atol=5e-5)
    assert np.shape(j["yaw_kf"]["P"]) == (2, 2)
    assert np.shape(j["tilt_kf"]["K"]) == (4, 2)
    assert j["accel_kf"]["K"] is None and j["accel_kf"]["observability_rank"] == 1
    assert j["input_hash"] == design.input_hash
    names = list(tomllib.loads((ROOT / "codegen" / "robot.toml").read_text())["trajectories"])
    assert names[:3] == ["l-curves", "square", "s-curve"] and "l-curves-exp" in names
    assert list(j["trajectories"]) == names
    assert j["trajectories"]["l-curves"]["segments"][1] == pytest.approx(
        [np.pi / 2, 9.0, 0.1, 0.0])
    assert j == json.loads(json.dumps(design_json(design)))


def test_json_writes_nothing(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["--json", "--out", str(out)]) == 0
    assert not out.exists()


# ---------------------------------------------------------------------------- trajectories

def _traj(*segs, v=0.1):
    return TrajectoryCfg("t", "T", v, (0.0, 0.0, 0.0), tuple(segs))


def test_normalise_lines_arcs_and_turns():
    t = normalise(_traj(SegmentCfg("turn", 0.5), SegmentCfg("line", 2.0),
                        SegmentCfg("turn", 0.25), SegmentCfg("turn", 0.5),
                        SegmentCfg("arc", 3.0, -0.2), SegmentCfg("turn", 1.0),
                        SegmentCfg("turn", -0.25)), 4)
    assert t.segments == ((0.5, 20.0, 0.1, 0.0), (0.75, 3.0, 0.1, -0.2), (0.75, 0.0, 0.0, 0.0))
    assert t.index == 4 and t.duration_s == pytest.approx(23.0)


def test_normalise_reverse_speed_keeps_positive_durations():
    t = normalise(_traj(SegmentCfg("line", 1.0), v=-0.2), 0)
    assert t.segments == ((0.0, 5.0, -0.2, 0.0),)


def test_shipped_trajectories(design):
    l_curves = design.trajectories[0]
    np.testing.assert_allclose(l_curves.segments, [[0.0, 28.0, 0.1, 0.0],
                                                   [np.pi / 2, 9.0, 0.1, 0.0],
                                                   [-np.pi / 2, 28.0, 0.1, 0.0]], rtol=1e-12)
    assert design.trajectories[2].segments == ((0.0, 30.0, 0.1, 0.1), (0.0, 30.0, 0.1, -0.1))
