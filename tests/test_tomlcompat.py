"""Python 3.10 is supported (pyproject: requires-python >= 3.10): TOML is read through one
fallback, codegen.tomlcompat (stdlib tomllib, else the tomli backport), everywhere (issue 12
item 3). The 3.10 interpreter itself runs in .ci/wheel-smoke (tests/test_packaging.py) when one is
installed; here the 3.10 path is simulated on this interpreter by hiding tomllib.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
COMPAT = ROOT / "codegen" / "tomlcompat.py"
DIRS = ("codegen", "host", "firmware", "tests", "bench", "fuzz")
DIRECT = re.compile(r"^\s*(import\s+(tomllib|tomli)\b|from\s+(tomllib|tomli)\s+import)", re.M)


def test_no_module_imports_tomllib_itself():
    offenders = []
    for d in DIRS:
        for p in sorted((ROOT / d).rglob("*.py")):
            if p == COMPAT:
                continue
            for m in DIRECT.finditer(p.read_text(encoding="utf-8")):
                line = p.read_text(encoding="utf-8")[:m.start()].count("\n") + 1
                offenders.append(f"{p.relative_to(ROOT)}:{line}")
    assert not offenders, ("import TOML with `from codegen.tomlcompat import tomllib` "
                           "(Python 3.10 has no tomllib): " + ", ".join(offenders))


# Hides the standard library's tomllib as on Python 3.10, then runs what reads TOML.
_HIDDEN = r"""
import sys
sys.modules["tomllib"] = None          # `import tomllib` now raises ModuleNotFoundError
from codegen.tomlcompat import tomllib
assert tomllib.__name__ == "tomli", tomllib.__name__
from codegen.config import load_config
from codegen import protocol
from host.link import link
from host.tools import monitor as cli_monitor
cfg = load_config()
print("hash", cfg.input_hash)
print("baud", link.board_baud())
print("dt", cli_monitor.imu_dt_s(protocol.DEFAULT_CONFIG))
from codegen.__main__ import main
sys.exit(main(["--check"]))
"""


def test_runs_without_stdlib_tomllib():
    pytest.importorskip("tomli", reason="tomli (a dev dependency) is needed to simulate 3.10")
    from codegen.config import load_config

    r = subprocess.run([sys.executable, "-c", _HIDDEN], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert f"hash {load_config().input_hash}" in r.stdout
    assert "baud 115200" in r.stdout and "dt 0.02" in r.stdout


def test_board_config_script_without_stdlib_tomllib(tmp_path):
    pytest.importorskip("tomli", reason="tomli (a dev dependency) is needed to simulate 3.10")
    out = tmp_path / "board_config.h"
    code = ("import sys, runpy; sys.modules['tomllib'] = None; "
            f"sys.argv = ['board_config.py', '--out', {str(out)!r}]; "
            f"runpy.run_path({str(ROOT / 'firmware' / 'board' / 'board_config.py')!r}, "
            "run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert "MOTOR_BAUD" in out.read_text()
