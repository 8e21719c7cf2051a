"""Makefile behaviour a user relies on (issue 12 items 5 and 16), run on a copy of the tree:

* `make report` is a file target with real prerequisites: nothing changed, nothing reruns;
* `make test` first checks firmware/generated/ against the config and stops, overwriting nothing,
  when a header was edited by hand; `make generate` regenerates it.
"""
from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")

FAKE_PY = """#!/bin/sh
# stands in for the venv's python: records what make ran, writes what the recipe would
echo "$*" >> calls.log
case "$*" in
  *"host report"*) mkdir -p build/report && echo report > build/report/report.md ;;
esac
"""


def _tree(tmp_path: Path) -> Path:
    dst = tmp_path / "tree"
    ignore = shutil.ignore_patterns("__pycache__", ".stamp", "*.pyc")
    for name in ("codegen", "host", "firmware"):
        shutil.copytree(ROOT / name, dst / name, ignore=ignore)
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy2(ROOT / name, dst / name)
    (dst / "stamp").write_text("")            # stands in for the venv stamp (STAMP=stamp)
    _age(dst, 1000)                           # everything old; the stamp newest of all
    os.utime(dst / "stamp", (time.time() - 500, time.time() - 500))
    return dst


def _age(tree: Path, seconds: float) -> None:
    t = time.time() - seconds
    for p in tree.rglob("*"):
        os.utime(p, (t, t))


def _touch(p: Path, ago: float = 0.0) -> None:
    t = time.time() - ago
    os.utime(p, (t, t))


def _make(tree: Path, *args: str, py: str | None = None, timeout: float = 300):
    env = dict(os.environ, PYTEST_ADDOPTS="--collect-only")   # never a real suite in the copy
    cmd = ["make", "--no-print-directory", "-C", str(tree), "STAMP=stamp", "HAVE_ARM_GCC=",
           f"PY={py or tree / 'fakepy'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


def _calls(tree: Path) -> list[str]:
    log = tree / "calls.log"
    calls = log.read_text().splitlines() if log.exists() else []
    log.unlink(missing_ok=True)
    return calls


def test_report_reruns_only_when_a_prerequisite_changed(tmp_path):
    tree = _tree(tmp_path)
    fake = tree / "fakepy"
    fake.write_text(FAKE_PY)
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)

    r = _make(tree, "report")
    assert r.returncode == 0, r.stderr
    assert any("host report" in c for c in _calls(tree))
    assert (tree / "build" / "report" / "report.md").is_file()

    r = _make(tree, "report")                              # nothing changed: nothing runs
    assert r.returncode == 0, r.stderr
    assert _calls(tree) == [], "make report reran with nothing changed"

    for changed in ("host/sim/plant.py", "firmware/core/src/control.c", "codegen/robot.toml"):
        path = tree / changed
        if not path.exists():                            # the tree moved on: any such file
            path = next(path.parent.glob("*" + path.suffix))
        _touch(path)
        r = _make(tree, "report")
        assert r.returncode == 0, r.stderr
        assert any("host report" in c for c in _calls(tree)), f"{changed} did not rerun it"
        _make(tree, "report")
        assert _calls(tree) == []


def test_make_test_refuses_a_hand_edited_header_and_generate_restores_it(tmp_path):
    tree = _tree(tmp_path)
    gen = tree / "firmware" / "generated"
    header = gen / "lqr_gain.h"
    original = header.read_text()
    (gen / ".stamp").write_text("")                       # headers generated, stamp current
    _touch(gen / ".stamp", ago=100)
    header.write_text(original + "/* tuned by hand */\n")   # newer than the stamp

    r = _make(tree, "test", py=sys.executable)
    assert r.returncode != 0, r.stdout + r.stderr
    assert "lqr_gain.h" in r.stderr and "make generate" in r.stderr, r.stderr
    assert "collected" not in r.stdout, "pytest ran although the headers are stale"
    assert header.read_text().endswith("/* tuned by hand */\n"), "make test overwrote the edit"

    r = _make(tree, "generate", py=sys.executable)
    assert r.returncode == 0, r.stderr
    assert header.read_text() == original
    r = _make(tree, "check-generated", py=sys.executable)
    assert r.returncode == 0, r.stderr
