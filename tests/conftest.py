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

# Every matrix here is tiny: OpenBLAS's worker threads only cost, and on a busy 2-core machine a
# lot (scipy's solve_triangular on a 6x6 took 28x the CPU time with them). Set before numpy is
# imported (pytest loads this file first); subprocesses of the tests inherit it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402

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

#: single tests (node id, or node id without parameters for all of them) -> markers. The slow ones
#: below were the longest of the quick subset (per-test CPU time, children included, and
#: `pytest --durations`: subprocess CLIs, hypothesis, whole closed-loop runs, the board twin, a
#: Dask cluster); each stays in `make test`, and where a test has cheap siblings (another
#: parametrization, another reader) one of them stays in the quick subset.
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
    # issue 12 item 20, second pass (CPU s each on the shared machine in brackets)
    "tests/test_sweep.py::test_dask_cluster_gives_the_same_table",                    # 10.6
    "tests/test_sweep.py::test_interrupted_sweep_resumes_without_losing_finished_runs",  # 6.8
    "tests/test_csv_readers.py::test_a_50_mb_field_is_one_line",                     # 1.8 + 0.8 x 8
    "tests/test_csv_readers.py::test_bom_and_gzip_are_read[plot]",                   # 1.6
    "tests/test_csv_readers.py::test_float64_extremes_are_a_clear_error_or_a_warning[1e308-plot]",
    "tests/test_csv_readers.py::test_float64_extremes_are_a_clear_error_or_a_warning[-1e308-plot]",
    "tests/test_csv_readers.py::test_plot_refuses_an_all_nan_log_and_names_empty_columns",
    "tests/test_pose_ekf.py::test_simulate_disturbance_set_cli",                      # 1.7
    "tests/test_tomlcompat.py::test_runs_without_stdlib_tomllib",                     # 1.5
    "tests/test_protocol.py::test_c_telemetry_decodes_in_python_bit_exactly",         # 1.4
    "tests/test_sim_log.py::test_gzip_log_and_reference_engine_precision",            # 1.4
    "tests/test_fw_math.py::test_coefficients_are_the_derived_ones",                  # 1.2
    "tests/test_skips_and_markers.py::test_under_ci_a_missing_toolchain_or_image_fails",  # 1.0 x 2
    "tests/test_write_config_disk.py::test_mount_point_and_symlink_targets_are_written",
    "tests/test_qkf.py::test_c_agrees_with_float64_reference_on_real_data[32]",
    "tests/test_qkf.py::test_c_agrees_with_float64_reference_on_real_data[08]",
    "tests/test_report.py::test_report_unwritable_out_is_one_line_exit_2",
    "tests/test_sim_runner.py::test_simulate_cli_bad_input_is_one_line_exit_2[args5---plot]",
    "tests/test_readme_claims.py::test_the_sweep_claims_are_in_the_reduced_sweep",   # 5.5
    "tests/test_sweep.py::test_random_settings_are_seeded_and_in_range",              # 1.0
    "tests/test_sweep.py::test_summary_statistics_and_plots",                         # 0.9
    "tests/test_sweep.py::test_workers_1_and_2_give_the_same_table_and_columns",      # 0.6
    "tests/test_sweep.py::test_estimator_choice_reaches_the_runs",                    # 0.5
    "tests/test_write_config_disk.py::test_write_error_is_one_line_and_keeps_the_config"
    "[readonly-Read-only file system]",                                               # 0.7
    # issue 21: two subprocesses of 13 closed-loop runs each; a sweep started and interrupted
    "tests/test_sweep.py::test_keep_heap_spares_a_runs_page_faults",                  # 2 x 1.0
    "tests/test_ctrl_c.py::test_a_sweep_started_with_sigint_ignored_stops_on_ctrl_c",  # 1.5
    # issue 21, the quick subset under pytest-xdist (CPU s, children included, per test): the
    # MCU-fault tests that boot a twin board of their own and run it for seconds (the watchdog
    # and power-on tests, which boot one too, stay quick)
    "tests/test_mcu_faults.py::test_a_driver_reset_is_noticed_its_setup_sent_again_and_the_run_stopped",  # 13.2
    "tests/test_mcu_faults.py::test_a_tripped_driver_is_detected_and_the_wheels_stay_zero_until_reset_and_start",  # 8.7
    "tests/test_mcu_faults.py::test_a_hung_main_loop_resets_the_mcu_which_comes_back_idle_and_says_why",  # 4.1
    "tests/test_evaluate.py::test_cross_validate_cli_one_candidate_and_bad_flags",     # 6.5
    "tests/test_workdir.py::test_codegen_in_a_working_folder_writes_there_and_hints_the_form_run",  # 4.3
    # sample suites run under pytest -n 2 (the one-process once_per_run case stays quick)
    "tests/test_skips_and_markers.py::test_a_failing_test_fails_a_parallel_run_and_shows_its_traceback",  # 2.2
    "tests/test_skips_and_markers.py::test_once_per_run_makes_shared_set_up_once_for_all_workers[xdist]",  # 2.0
    "tests/test_skips_and_markers.py::test_under_ci_the_rule_holds_in_parallel_workers",  # 1.8
)
#: the board twin (the K64F image on unicorn, ~50 s CPU in all): the tests on the shared booted
#: board stay quick (boot, clocks, sensor set-up, link handshake), the ones that boot or run a
#: board of their own are slow
_TWIN_QUICK = (
    "test_boot_reaches_the_main_loop_with_fpu_and_watchdog_handled",
    "test_clock_ends_in_pee_at_120_mhz_with_the_documented_dividers",
    "test_fll_reference_in_range_and_mcg_c2_read_modify_write",
    "test_sensor_configuration_registers_match_the_datasheets",
    "test_each_tick_reads_13_plus_7_bytes_at_the_i2c_rate",
    "test_sensor_samples_reach_the_core_as_the_datasheet_formats_quantise_them",
    "test_link_handshake_through_the_hc06",
    "test_hc06_name_is_not_rewritten_at_every_boot",
    "test_no_address_lost_after_a_repeated_start",
    "test_twin_cli_prints_the_simulate_json_keys",
)
TEST_MARKS = {name: ("slow",) for name in _SLOW_TESTS}
#: parametrizations kept in the quick subset although their test is marked slow above (the
#: step-by-step core/reference comparison's "[lqr-agm-l-curves]" was here after its ids had
#: changed, so it was slow all along: 2.2 s; tests/test_sim_runner.py's whole-scenario
#: core/reference agreement stays quick)
KEEP_FAST = {
    "tests/test_console.py::test_same_output_and_status_as_python_m[argv2]",
    "tests/test_console.py::test_same_output_and_status_as_python_m[argv3]",
}


def _test_marks(item) -> tuple:
    """The markers conftest gives one collected test."""
    name = item.module.__name__.rpartition(".")[2] if item.module else ""
    marks = MODULE_MARKS.get(name, ())
    if item.nodeid in KEEP_FAST:
        return marks
    base = item.nodeid.partition("[")[0]
    marks += TEST_MARKS.get(item.nodeid, TEST_MARKS.get(base, ()))
    if name == "test_twin" and base.rpartition("::")[2] not in _TWIN_QUICK:
        marks += ("slow",)
    return marks

#: a skip reason naming a missing toolchain or image (what CI must have)
TOOLCHAIN_SKIP = re.compile(
    r"arm-none-eabi|qemu|\bgcc\b|\bclang\b|llvm|\bmake\b|toolchain|\.elf\b|\bimage\b|"
    r"build/(mps2|k64f)", re.I)


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


#: `--quick` (make test-fast): a property test runs this fraction of its examples (at least
#: QUICK_MIN_EXAMPLES); `make test` runs them all
QUICK_FRACTION = 0.2
QUICK_MIN_EXAMPLES = 25


def pytest_addoption(parser):
    parser.addoption("--quick", action="store_true", default=False,
                     help="the quick subset's settings (make test-fast): hypothesis tests run "
                          f"{QUICK_FRACTION:g} of their max_examples (at least "
                          f"{QUICK_MIN_EXAMPLES}); without it every test runs in full")
    parser.addoption("--cpu-times", metavar="PREFIX", default=None,
                     help="record each test's CPU seconds (its process and the subprocesses it "
                          "waited for) into PREFIX-<worker>.jsonl; python "
                          "tests/profile_helpers.py PREFIX prints the most expensive "
                          "(make test-profile)")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    prefix = item.config.getoption("--cpu-times")
    if not prefix:
        yield
        return
    import profile_helpers

    yield from profile_helpers.timed(profile_helpers.Recorder(prefix), item.nodeid)


def _quick_hypothesis(item) -> None:
    from hypothesis import settings

    fn = getattr(item, "obj", None)
    s = getattr(fn, "_hypothesis_internal_use_settings", None)
    if s is None or s.max_examples <= QUICK_MIN_EXAMPLES:
        return
    n = max(QUICK_MIN_EXAMPLES, int(s.max_examples * QUICK_FRACTION))
    fn._hypothesis_internal_use_settings = settings(s, max_examples=n)


#: the longest tests (make test-profile: the wheel in a fresh venv, the fuzz smoke, the shared
#: report run that other tests wait for), run first: started late, one of them would leave the
#: other workers idle at the end of a parallel run
RUN_FIRST = (
    "tests/test_packaging.py::test_installed_wheel_simulates_replays_and_designs",
    "tests/test_report.py::test_report_writes_figures_metrics_and_markdown",
    "tests/test_fuzz_harness.py::test_make_fuzz_reaches_the_validation_branches_and_reports_coverage",
)


def pytest_collection_modifyitems(config, items):
    first = {nodeid: k for k, nodeid in enumerate(RUN_FIRST)}
    items.sort(key=lambda item: first.get(item.nodeid, len(first)))     # stable: the rest as collected
    quick = config.getoption("--quick")
    for item in items:
        if quick:
            _quick_hypothesis(item)
        for mark in _test_marks(item):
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


def shared_dir(tmp_path_factory) -> "os.PathLike":
    """A folder every test process of this run sees: under pytest-xdist (make test, make
    test-fast) the run's temporary root, which holds each worker's basetemp; without xdist the
    session's basetemp."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def once_per_run(tmp_path_factory, name: str, make):
    """``make(folder)`` run once per test run however many xdist workers ask for it: the first
    runs it under a file lock into ``shared_dir()/name`` and pickles its result beside it; the
    others wait on the lock and load that. Returns (folder, result). An exception in ``make``
    is raised in every worker that asks (each retries it: nothing is pickled)."""
    import pickle

    from filelock import FileLock

    root = shared_dir(tmp_path_factory)
    out, done = root / name, root / f"{name}.pickle"
    with FileLock(str(root / f"{name}.lock")):
        if not done.exists():
            out.mkdir(exist_ok=True)
            done.write_bytes(pickle.dumps(make(out)))
        return out, pickle.loads(done.read_bytes())


@pytest.fixture(scope="session")
def full_report(tmp_path_factory):
    """`python -m host report --seed 2` once per run (every chapter-6 run, the figures, the
    reduced sweep section: about a minute of CPU): (folder, CompletedProcess). test_report.py
    checks the job end to end on it, test_readme_claims.py the sweep claims of its section; the
    tests only read the folder."""
    import subprocess
    import sys

    def run(out):
        return subprocess.run([sys.executable, "-m", "host", "report", "--out", str(out),
                               "--seed", "2"],
                              cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                              capture_output=True, text=True, timeout=1200)

    out, r = once_per_run(tmp_path_factory, "full-report", run)
    assert r.returncode == 0, r.stderr[-4000:]
    return out, r
