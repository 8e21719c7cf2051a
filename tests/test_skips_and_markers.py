"""Skips cannot pass silently (issue 12 item 20): pytest lists every skip with its reason (-rs),
under CI=true a skip for a missing toolchain or image fails (tests/conftest.py), and the quick
subset (`make test-fast`) deselects the slow, QEMU and socket tests."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from codegen.tomlcompat import tomllib

ROOT = Path(__file__).resolve().parent.parent
FAST = "not slow and not qemu and not socket"

SAMPLE = '''
import pytest

@pytest.mark.skipif(True, reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_needs_toolchain():
    pass

def test_needs_image():
    pytest.skip("build/mps2/firmware-pil.elf missing")

@pytest.mark.skipif(True, reason="needs unshare -rm and tmpfs mounts")
def test_needs_a_kernel_feature():
    pass

def test_plain():
    pass
'''


def _run_sample(tmp_path: Path, ci: str | None, sample: str = SAMPLE, args: tuple = ()):
    d = tmp_path / "suite"
    d.mkdir(exist_ok=True)
    shutil.copy(ROOT / "tests" / "conftest.py", d / "conftest.py")
    (d / "test_sample.py").write_text(sample)
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "PYTEST_XDIST_WORKER")}
    if ci is not None:
        env["CI"] = ci
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                           *args, "--rootdir", str(d), str(d)], cwd=d, env=env,
                          capture_output=True, text=True, timeout=120)


def test_pyproject_reports_skips():
    opts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "-rs" in opts["addopts"].split()
    names = {m.split(":")[0] for m in opts["markers"]}
    assert {"slow", "qemu", "socket"} <= names


def test_skips_are_listed_with_their_reason(tmp_path):
    r = _run_sample(tmp_path, ci=None)
    assert r.returncode == 0, r.stdout
    assert "1 passed, 3 skipped" in r.stdout
    assert "arm-none-eabi-gcc or qemu-system-arm not installed" in r.stdout
    assert "firmware-pil.elf missing" in r.stdout


@pytest.mark.parametrize("ci", ["true", "1"])
def test_under_ci_a_missing_toolchain_or_image_fails(tmp_path, ci):
    r = _run_sample(tmp_path, ci=ci)
    assert r.returncode == 1, r.stdout
    # the skipif in setup reports as an error, the pytest.skip() in the body as a failure
    assert "1 failed, 1 passed, 1 skipped, 1 error" in r.stdout
    assert "CI=true: skipped for a missing toolchain or image" in r.stdout
    assert "needs unshare" in r.stdout                   # not a toolchain: still a (listed) skip


def test_under_ci_the_rule_holds_in_parallel_workers(tmp_path):
    """`make test` runs the suite on pytest-xdist workers: the CI rule (a hook in the workers'
    conftest) still turns a toolchain skip into a failure in the controller's summary."""
    r = _run_sample(tmp_path, ci="true", args=("-n", "2"))
    assert r.returncode == 1, r.stdout
    assert "1 failed, 1 passed, 1 skipped, 1 error" in r.stdout
    assert "CI=true: skipped for a missing toolchain or image" in r.stdout


FAILING = '''
def test_plain():
    pass

def test_breaks():
    measured = 1
    assert measured == 2, "the failure message"
'''


def test_a_failing_test_fails_a_parallel_run_and_shows_its_traceback(tmp_path):
    r = _run_sample(tmp_path, ci=None, sample=FAILING, args=("-n", "2"))
    assert r.returncode == 1, r.stdout
    assert "1 failed, 1 passed" in r.stdout
    assert "def test_breaks():" in r.stdout and "AssertionError: the failure message" in r.stdout
    assert "_ test_breaks _" in r.stdout and "test_sample.py:7: AssertionError" in r.stdout


SHARED = '''
import os
import pytest
from conftest import once_per_run

def _make(out):
    with open(os.environ["COUNT_FILE"], "a") as fh:
        fh.write(os.environ.get("PYTEST_XDIST_WORKER", "main") + "\\n")
    (out / "data.txt").write_text("made")
    return {"answer": 42}

@pytest.fixture(scope="session")
def shared(tmp_path_factory):
    return once_per_run(tmp_path_factory, "shared", _make)

@pytest.mark.parametrize("k", range(8))
def test_uses_it(shared, k):
    out, result = shared
    assert result == {"answer": 42} and (out / "data.txt").read_text() == "made"
'''


@pytest.mark.parametrize("args", [("-n", "2"), ()], ids=["xdist", "one-process"])
def test_once_per_run_makes_shared_set_up_once_for_all_workers(tmp_path, monkeypatch, args):
    """conftest.once_per_run (the session's report run): made by one worker, loaded by the
    other, and made once without xdist too."""
    count = tmp_path / "made.txt"
    monkeypatch.setenv("COUNT_FILE", str(count))
    r = _run_sample(tmp_path, ci=None, sample=SHARED, args=args)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "8 passed" in r.stdout
    assert len(count.read_text().splitlines()) == 1, count.read_text()


BUSY = '''
import subprocess
import sys

def test_idle():
    pass

def test_busy_child():
    subprocess.run([sys.executable, "-c", "x = 0\\nfor i in range(3_000_000): x += i"], check=True)
'''


def test_cpu_times_count_a_tests_subprocesses(tmp_path):
    """--cpu-times (make test-profile): one row per test, a CLI's CPU counted as the test's."""
    import profile_helpers

    (tmp_path / "suite").mkdir()
    shutil.copy(ROOT / "tests" / "profile_helpers.py", tmp_path / "suite" / "profile_helpers.py")
    prefix = tmp_path / "prof" / "cpu"
    r = _run_sample(tmp_path, ci=None, sample=BUSY, args=("--cpu-times", str(prefix)))
    assert r.returncode == 0, r.stdout + r.stderr
    rows = {}
    for line in (tmp_path / "prof" / "cpu-main.jsonl").read_text().splitlines():
        row = json.loads(line)
        rows[row["id"]] = row
    assert set(rows) == {"test_sample.py::test_idle", "test_sample.py::test_busy_child"}
    assert rows["test_sample.py::test_busy_child"]["children_s"] > 0.05
    assert rows["test_sample.py::test_idle"]["children_s"] < 0.05
    text = profile_helpers.summary(str(prefix), 5)
    assert text.startswith("2 tests, ") and text.index("test_busy_child") < text.index("test_idle")


def _collected(args: tuple = ()) -> list[str]:
    r = subprocess.run([sys.executable, "-m", "pytest", "-o", "addopts=", "--collect-only", "-q",
                        *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return [line for line in r.stdout.splitlines() if "::" in line]


def _whole_suite(session) -> bool:
    """This run collected every test module with no -m or -k deselection (make test): its own
    items are then what a collection in a subprocess would list."""
    opt = session.config.option
    if getattr(opt, "markexpr", "") or getattr(opt, "keyword", ""):
        return False
    on_disk = {p.name for p in (ROOT / "tests").glob("test_*.py")}
    return on_disk <= {Path(str(item.fspath)).name for item in session.items}


@pytest.mark.slow      # collects the whole suite (or, under make test, reads this run's items)
def test_fast_subset_leaves_out_slow_qemu_and_socket_modules(request):
    from _pytest.mark.expression import Expression

    if _whole_suite(request.session):
        items = request.session.items
        fast_expr = Expression.compile(FAST)
        every = {item.nodeid for item in items}
        ids = [item.nodeid for item in items if fast_expr.evaluate(
            lambda name, item=item, **_: item.get_closest_marker(name) is not None)]
    else:
        ids = _collected(("-m", FAST))
        every = set(_collected())
    assert len(ids) > 300, len(ids)
    assert set(ids) < every
    for module in ("test_qemu.py", "test_qemu_link.py", "test_pil.py", "test_link.py",
                   "test_packaging.py", "test_make_targets.py"):
        assert not any(i.startswith(f"tests/{module}::") for i in ids), module
    assert any(i.startswith("tests/test_codegen_render.py::") for i in ids)
    assert not any(i.startswith("tests/test_core_modules.py::test_control_law_matches_reference")
                   for i in ids)
    # every test conftest names exists (a renamed test would silently lose its mark)
    bases = {i.partition("[")[0] for i in every}
    import conftest

    for name in list(conftest.TEST_MARKS) + sorted(conftest.KEEP_FAST) + list(conftest.RUN_FIRST):
        assert name in every or name in bases, name
    for name in conftest._TWIN_QUICK:
        assert f"tests/test_twin.py::{name}" in bases, name


def test_quick_runs_a_fifth_of_each_property_tests_examples():
    """`make test-fast` passes --quick: conftest cuts max_examples to a fifth (at least 25);
    hypothesis honours it (the test body runs that many times), `make test` runs them all."""
    import types

    from hypothesis import given, settings, strategies as st

    import conftest

    calls = []

    @settings(max_examples=300, deadline=None, database=None)
    @given(st.integers())
    def prop(x):
        calls.append(x)

    @settings(max_examples=20, deadline=None, database=None)
    @given(st.integers())
    def small(x):
        pass

    for fn in (prop, small):
        conftest._quick_hypothesis(types.SimpleNamespace(obj=fn))
    conftest._quick_hypothesis(types.SimpleNamespace(obj=test_pyproject_reports_skips))
    assert prop._hypothesis_internal_use_settings.max_examples == 60
    assert small._hypothesis_internal_use_settings.max_examples == 20
    prop()
    assert 0 < len(calls) <= 60
    make = (ROOT / "Makefile").read_text()
    fast = make[make.index("\ntest-fast:"):].split("\n\n")[0]
    assert "--quick" in fast and f'-m "{FAST}"' in fast
    test = make[make.index("\ntest:"):].split("\n\n")[0]
    assert "--quick" not in test
