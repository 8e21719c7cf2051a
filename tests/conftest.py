"""Suite-wide pytest rules (issue 12 item 20).

Markers (declared in pyproject.toml): ``slow`` (longer than a few seconds), ``qemu`` (needs
qemu-system-arm and an ARM image), ``socket`` (talks to a fake or emulated firmware over TCP).
The modules listed below get their marker here, so a new test in them is marked too;
``make test-fast`` deselects all three, ``make test`` runs everything.

Skips are reported (``-rs`` in pyproject's addopts). Under CI (``CI=true``, set by .ci/run and by
every CI service) a test skipped because a toolchain or a built image is missing fails instead:
CI installs them, so such a skip means the check did not run.
"""
from __future__ import annotations

import os
import re

import pytest

#: module name -> markers every test in it gets
MODULE_MARKS = {
    "test_qemu": ("qemu", "slow"),
    "test_qemu_link": ("qemu", "socket", "slow"),
    "test_qemu_safety": ("qemu", "socket", "slow"),
    "test_qemu_tilt": ("qemu", "slow"),
    "test_pil": ("qemu", "socket"),
    "test_link": ("socket",),
    "test_monitor": ("socket",),
    "test_safety_link": ("socket",),
    "test_calibrate_cli": ("socket",),
    "test_calibration_checks": ("socket",),
    "test_packaging": ("slow",),          # builds and installs the wheel in a fresh venv
    "test_make_targets": ("slow",),       # runs make on a copy of the tree
    "test_make_toolchain": ("slow",),
    "test_firmware_image": ("slow",),     # builds the K64F image
    "test_config_fuzz": ("slow",),        # hypothesis over the config, subprocesses
    "test_fuzz_harness": ("slow",),       # clang builds of the fuzz harnesses
}

#: single tests (node id without parameters) -> markers. The slow ones below were the longest
#: of the quick subset (`pytest --durations`: subprocess CLIs, hypothesis, whole closed-loop runs);
#: measured with them out, `make test-fast` is given in the README.
_SLOW_TESTS = (
    "tests/test_core_modules.py::test_control_law_matches_reference",
    "tests/test_core_closed_loop.py::test_core_matches_reference_step_by_step",
    "tests/test_replay.py::test_columns_in_any_order_and_extra_columns",
    "tests/test_replay.py::test_replay_baselines_track_the_truth",
    "tests/test_replay.py::test_other_rate_nonuniform_log_uses_the_median_dt",
    "tests/test_replay.py::test_bad_arguments_exit_2",
    "tests/test_replay.py::test_replay_matches_the_closed_loop_filters_after_start",
    "tests/test_protocol_decoder.py::test_python_decoder_result_does_not_depend_on_chunking",
    "tests/test_protocol_decoder.py::test_mangled_streams_resynchronise_on_the_next_good_frame",
    "tests/test_protocol_decoder.py::test_endless_garbage_keeps_memory_bounded_and_recovers",
    "tests/test_sim_log.py::test_estimator_flag_thesis_is_the_default_and_unknown_is_exit_2",
    "tests/test_sim_log.py::test_slope_log_truth_and_height",
    "tests/test_sim_runner.py::test_simulate_cli_json_and_plots",
    "tests/test_codegen_config.py::test_subprocess_no_traceback",
    "tests/test_fw_math.py::test_atan2_hypothesis",
    "tests/test_fw_math.py::test_sin_cos_hypothesis",
    "tests/test_fw_math.py::test_wrap_pi_hypothesis",
    "tests/test_console.py::test_same_output_and_status_as_python_m",
)
TEST_MARKS = {name: ("slow",) for name in _SLOW_TESTS}
#: parametrizations kept in the quick subset although their test is marked slow above
KEEP_FAST = {
    "tests/test_core_closed_loop.py::test_core_matches_reference_step_by_step[lqr-agm-l-curves]",
    "tests/test_console.py::test_same_output_and_status_as_python_m[argv2]",
    "tests/test_console.py::test_same_output_and_status_as_python_m[argv3]",
}

#: a skip reason naming a missing toolchain or image (what CI must have)
TOOLCHAIN_SKIP = re.compile(
    r"arm-none-eabi|qemu|\bgcc\b|\bclang\b|llvm|\bmake\b|toolchain|\.elf\b|\bimage\b|"
    r"build/(mps2|k64f)", re.I)


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.module.__name__.rpartition(".")[2] if item.module else ""
        marks = MODULE_MARKS.get(name, ())
        if item.nodeid not in KEEP_FAST:
            marks += TEST_MARKS.get(item.nodeid.partition("[")[0], ())
        for mark in marks:
            if mark not in item.keywords:
                item.add_marker(getattr(pytest.mark, mark))


def _skip_reason(rep) -> str:
    lr = rep.longrepr
    if isinstance(lr, tuple) and len(lr) == 3:
        return str(lr[2])
    return str(lr)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if rep.skipped and not hasattr(rep, "wasxfail") and in_ci():
        reason = _skip_reason(rep)
        if TOOLCHAIN_SKIP.search(reason):
            rep.outcome = "failed"
            rep.longrepr = (f"CI=true: skipped for a missing toolchain or image, which CI must "
                            f"install ({reason})")
