"""Issue 20: the health monitor (firmware/core/src/health.c) and fault injection in the board
twin (host/twin/inject.py, `python -m host twin --inject KIND@SECONDS`).

Host-core part: each check of health.c on the cffi core, at its threshold and one step past it
(thresholds from codegen/health.py, i.e. the config and datasheet figures, not from the C
header), latching only while running. Twin part (marked twin, slow): the unchanged K64F image,
l-curves, LQR, ekf feedback, each implemented kind injected at 2 s (the latching kinds into one
run forked at the injection, tests/twin_fanout.py): detected within 0.5 s
(encoder kinds within 1.0 s), both wheel commands zero within 0.1 s of detection and staying
zero to the end of the run, the true position at most 0.3 m from the reference after the
injection."""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.firmware_helpers import make as make_in_checkout  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


# ------------------------------------------------------------------------------ host core
def _design():
    from codegen.config import load_config
    from codegen.health import design_from_config

    return design_from_config(load_config(ROOT / "codegen" / "robot.toml"))


def _bits(*names):
    from host.core.enums import FAULT_BITS

    return sum(FAULT_BITS[n] for n in names)


class Live:
    """A started core on l-curves fed a live robot at rest: noisy IMU, creeping encoders."""

    def __init__(self, start=True):
        from host.core import params
        from host.core.app import CoreApp

        self.app = CoreApp(params.load(None, controller="lqr", feedback="ekf", trajectory="l-curves"))
        self.rng = np.random.default_rng(7)
        self.enc = [0, 0]
        self.dec = int(self.app.params.decimation)
        if start:
            self.app.start()

    def imu(self):
        base = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 9.80665, 20.0, 0.0, -40.0])
        return base + self.rng.normal(0, 1, 9) * np.r_[[2.5e-3] * 3, [0.02] * 3, [0.5] * 3]

    def step(self, imu=None, denc=(3, 3)):
        self.enc = [self.enc[0] + denc[0], self.enc[1] + denc[1]]
        return self.app.step(self.imu() if imu is None else imu, self.enc)

    def control_aligned(self):
        """Steps until the next step is a control step (tick % decimation == 0)."""
        while True:
            r = self.step()
            if (int(r["tick"]) + 1) % self.dec == 0:
                return r


def _disturbance_sets():
    from host.sim import config

    return [None] + sorted(config.load(None).base.tables["sim"]["disturbance_sets"])


@pytest.mark.parametrize("dset", _disturbance_sets())
def test_no_health_fault_on_any_valid_run(dset):
    """Every scenario (thesis ones, fast trajectories) under every disturbance set (pushes,
    slips, turns, far start), LQR with ekf and Klancar with agm: no fault at all."""
    from host.sim import config
    from host.sim import runner
    from host.sim.disturbances import apply_disturbance_set

    base = config.load(None)
    cfg = base if dset is None else apply_disturbance_set(base, dset)
    for sc in config.scenario_names(cfg):
        for ctl, fb in (("lqr", "ekf"), ("klancar", "agm")):
            res = runner.simulate(cfg, sc, ctl, fb)
            f = int(np.bitwise_or.reduce(res.rec["faults"].astype(np.int64)))
            assert f == 0, (dset, sc, ctl, fb, hex(f))
            assert int(res.rec["state"][-1]) == 2                 # DONE


def test_live_robot_at_rest_is_healthy():
    lv = Live()
    out = [lv.step() for _ in range(300)]
    assert all(int(r["faults"]) == 0 for r in out)
    assert int(out[-1]["state"]) == 1


@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_stuck_sensor_latches_after_the_window_and_not_before(sensor):
    h = _design()
    lv = Live()
    for _ in range(20):
        lv.step()
    frozen = lv.imu()
    sl = slice(0, 3) if sensor == "gyro" else slice(3, 6)
    floor = h.gyro_floor_rad_s if sensor == "gyro" else h.accel_floor_m_s2
    recs = []
    for k in range(2 * h.stuck_samples + 3):
        s = lv.imu()
        # within the floor of the first frozen sample: 0.4 LSB of dither is "unchanged"
        s[sl] = frozen[sl] + 0.4 * floor * (1 if k % 2 else -1)
        recs.append(lv.step(s))
    f = [int(r["faults"]) & _bits("IMU_STUCK") for r in recs]
    first = f.index(_bits("IMU_STUCK"))
    # each sensor is checked every other sample: stuck_samples checks after the freeze
    assert 2 * (h.stuck_samples - 1) - 1 <= first <= 2 * h.stuck_samples, f


def test_two_lsb_of_noise_is_not_stuck():
    h = _design()
    lv = Live()
    base = lv.imu()
    for k in range(5 * h.stuck_samples):
        s = base.copy()
        s[0:3] += 2.0 * h.gyro_floor_rad_s * ((k % 3) - 1)
        s[3:6] += 2.0 * h.accel_floor_m_s2 * ((k % 3) - 1)
        r = lv.step(s)
    assert int(r["faults"]) == 0


@pytest.mark.parametrize("axis,attr", [(2, "gyro_sat_rad_s"), (5, "accel_sat_m_s2")])
def test_saturated_axis_latches_after_its_window(axis, attr):
    h = _design()
    lv = Live()
    for _ in range(10):
        lv.step()
    fs = getattr(h, attr)
    recs = []
    for k in range(2 * h.saturated_samples + 2):
        s = lv.imu()
        s[axis] = -fs * 1.00001 if axis != 5 else fs * 1.00001
        recs.append(int(lv.step(s)["faults"]))
    sat = _bits("IMU_SATURATED")
    first = next(k for k, f in enumerate(recs) if f & sat)
    assert 2 * (h.saturated_samples - 1) - 1 <= first <= 2 * h.saturated_samples - 1, recs


def test_just_below_full_scale_is_not_saturated():
    h = _design()
    lv = Live()
    for _ in range(3 * h.saturated_samples):
        s = lv.imu()
        s[2] = h.gyro_sat_rad_s * 0.999
        r = lv.step(s)
    assert int(r["faults"]) & _bits("IMU_SATURATED") == 0


@pytest.mark.parametrize("what", ["accel-zero-g", "accel-high", "mag-low", "mag-high",
                                  "mag-full-scale"])
def test_out_of_physical_range_latches(what):
    h = _design()
    lv = Live()
    for _ in range(10):
        lv.step()
    recs = []
    for _ in range(h.range_samples + 2):
        s = lv.imu()
        if what == "accel-zero-g":
            s[3:6] = s[3:6] - [0, 0, 9.80665]            # free fall / a dead bus: about 0 g
        elif what == "accel-high":
            s[5] = h.accel_norm_hi_m_s2 * 1.01
        elif what == "mag-low":
            s[6:9] *= 0.5 * h.mag_min_uT / 44.7
        elif what == "mag-full-scale":
            s[6] = h.mag_sat_uT
        else:
            s[6:9] *= 1.2 * h.mag_max_uT / 44.7
        recs.append(int(lv.step(s)["faults"]))
    rng = _bits("IMU_RANGE")
    assert recs[h.range_samples - 2] & rng == 0 and recs[h.range_samples - 1] & rng


def test_encoder_step_above_the_top_speed_latches_and_at_it_does_not():
    h = _design()
    for step, expect in ((h.enc_step_counts, 0), (h.enc_step_counts + 1, 1)):
        lv = Live()
        lv.control_aligned()
        for _ in range(lv.dec):
            lv.step(denc=(0, 0))                        # one control step primes the counts
        r = None
        for k in range(lv.dec):
            r = lv.step(denc=(step, 3) if k == 0 else (0, 0))
            if k == 0:
                assert int(r["control_ran"]) == 1
        got = bool(int(r["faults"]) & _bits("ENC_STEP"))
        assert got == bool(expect), (step, hex(int(r["faults"])))


def test_commanded_wheel_without_counts_is_a_stall():
    h = _design()
    lv = Live()
    first = None
    for k in range(lv.dec * (h.stall_steps + 4)):
        r = lv.step(denc=(0, 3))                        # right wheel never counts
        if first is None and int(r["faults"]) & _bits("ENC_STALL"):
            first = k
    assert first is not None
    # the first control step primes the counts, the next stall_steps see none
    assert first <= lv.dec * (h.stall_steps + 2)
    assert np.all(r["wheel_rad_s"] == 0.0)


def test_wheels_turning_against_a_still_gyro_blame_the_wheels():
    h = _design()
    lv = Live()
    # wheels: +-n counts per IMU sample, a turn of (2 n c / L) / dt_imu the gyro does not see
    n = 120
    r = None
    for _ in range(lv.dec * (h.yaw_steps + 3)):
        r = lv.step(denc=(n, -n))
    f = int(r["faults"])
    assert f & _bits("WHEEL_YAW") and not f & _bits("GYRO_YAW"), hex(f)


def test_gyro_turning_against_still_wheels_and_field_blames_the_gyro():
    h = _design()
    lv = Live()
    r = None
    for _ in range(lv.dec * (h.yaw_steps + 3)):
        s = lv.imu()
        s[2] = 2.0 * h.yaw_mismatch_rad / h.yaw_steps / h.control_dt_s   # 2x the threshold
        r = lv.step(s)
    f = int(r["faults"])
    assert f & _bits("GYRO_YAW") and not f & _bits("WHEEL_YAW"), hex(f)


def test_checks_do_not_latch_while_idle_but_do_on_start():
    h = _design()
    lv = Live(start=False)
    s = lv.imu()
    for _ in range(2 * h.stuck_samples):
        r = lv.step(s)
    assert int(r["faults"]) == 0 and int(r["state"]) == 0
    lv.app.start()
    r = lv.step(s)
    assert int(r["faults"]) & _bits("IMU_STUCK") and int(r["state"]) == 3


def test_thresholds_in_the_header_are_the_design():
    from codegen import render
    from codegen.config import load_config
    from codegen.design import build_design

    d = build_design(load_config(ROOT / "codegen" / "robot.toml"))
    text = render.render_all(d)["health_params.h"]
    assert (ROOT / "firmware" / "generated" / "health_params.h").read_text() == text
    h = _design()
    assert f"#define HEALTH_ENC_STEP_COUNTS {h.enc_step_counts}\n" in text
    # 1.5 x 120 rpm over 0.1 s at 4800 counts per turn
    assert h.enc_step_counts == math.ceil(1.5 * 120 / 60 * 0.1 * 4800 - 1e-6)
    assert h.gyro_log10_false < -9 and h.accel_log10_false < -9


def test_a_stuck_window_a_healthy_sensor_would_trip_is_refused():
    from codegen.config import load_config, ConfigError
    from codegen.health import design_from_tables

    cfg = load_config(ROOT / "codegen" / "robot.toml")
    t = dict(cfg.tables)
    t["health"] = dict(t["health"], stuck_s=0.04, stuck_lsb=3.0)
    with pytest.raises(ConfigError, match="health.stuck_s"):
        design_from_tables(t, 0.02, 0.1, 4800)


# ------------------------------------------------------------------------------ framework
def test_registry_has_every_kind_of_the_issue():
    from host.twin import inject

    assert set(inject.kind_names()) == {"imu-frozen", "gyro-stuck", "accel-dead", "whoami",
                                   "encoder-frozen", "encoder-jump", "driver-fault",
                                   "driver-reset", "loop-hang", "replay-start"}
    assert set(inject.implemented_kinds()) == set(inject.kind_names())


@pytest.mark.parametrize("spec,msg", [("nope@4", "unknown kind"), ("gyro-stuck", "KIND@SECONDS"),
                                      ("gyro-stuck@x", "not a time"),
                                      ("gyro-stuck@-1", ">= 0"), ("gyro-stuck@inf", "finite")])
def test_bad_inject_specs_are_user_errors(spec, msg):
    from host.errors import UserError
    from host.twin import inject

    with pytest.raises(UserError, match=msg):
        inject.parse(spec)


def test_cli_rejects_a_bad_inject_without_a_traceback():
    p = subprocess.run([sys.executable, "-m", "host", "twin", "--inject", "bogus@1"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "unknown kind 'bogus'" in p.stderr
    assert "Traceback" not in p.stderr


def test_measure_on_synthetic_records():
    from host.core.app import OUTPUT_DTYPE
    from host.twin import inject

    n, dt = 100, 0.02
    rec = np.zeros(n, OUTPUT_DTYPE)
    rec["state"] = 1
    rec["wheel_rad_s"] = 1.0
    rec["pose_ref"][:, 0] = np.arange(n) * 0.01          # the reference moves along x
    truth = np.zeros((n, 3))
    truth[:, 0] = np.arange(n) * 0.01
    # fault at sample 55, wheels zero from 57 on, the robot coasts 0.05 m after the stop
    rec["faults"][55:] = _bits("IMU_STUCK")
    rec["state"][55:] = 3
    rec["wheel_rad_s"][57:] = 0.0
    truth[55:, 0] = 0.54 + np.minimum(np.arange(n - 55), 5) * 0.01
    inj = inject.Injection("gyro-stuck", 1.0)
    inj.applied_k = 50
    j = inject.measure(rec, truth, dt, inj)
    assert j["kind"] == "gyro-stuck" and j["t_s"] == 1.0
    assert j["detected_s"] == pytest.approx(1.1) and j["fault"] == ["IMU_STUCK"]
    assert j["stopped_s"] == pytest.approx(1.14)
    # reference held at its last running value (0.54 m): the truth goes to 0.59 m
    assert j["max_excursion_m"] == pytest.approx(0.05, abs=1e-6)
    rec["wheel_rad_s"][-1] = 0.5                          # moves again at the end: not stopped
    assert inject.measure(rec, truth, dt, inj)["stopped_s"] is None
    rec["faults"][:] = 0
    assert inject.measure(rec, truth, dt, inj)["detected_s"] is None


# ------------------------------------------------------------------------------ twin
SENSOR_KINDS = ("imu-frozen", "gyro-stuck", "accel-dead", "whoami", "encoder-frozen",
                "encoder-jump")
ELF = Path(os.environ.get("TWIN_ELF") or ROOT / "build" / "k64f" / "firmware.elf")
T_INJECT = 2.0     # s after START: the run is under way (wheels turning: asserted below)


@pytest.fixture(scope="module")
def image():
    pytest.importorskip("unicorn")
    pytest.importorskip("elftools")
    if shutil.which("arm-none-eabi-gcc") and not os.environ.get("TWIN_ELF"):
        p = make_in_checkout("flash-ready")
        assert p.returncode == 0, p.stdout + p.stderr
    if not ELF.exists():
        pytest.skip("no K64F image and no arm-none-eabi-gcc to build it")
    return ELF


#: the kinds that latch a fault bit (the motor driver's: MOTOR_DRIVER, host/twin/faults_mcu.py)
LATCHING_KINDS = SENSOR_KINDS + ("driver-fault", "driver-reset")


def _fanned_out_seconds() -> float:
    """Enough run after the injection for the longest detection bound and 0.3 s standing still
    (the run's length draws its sensor noise: the same for every run compared)."""
    from host.twin.inject import REGISTRY

    return T_INJECT + max(REGISTRY[k].detect_within_s for k in LATCHING_KINDS) + 0.5


@pytest.fixture(scope="module")
def latching_runs(image, tmp_path_factory):
    """{kind: twin_fanout.Run}: every latching kind injected at T_INJECT into the same run, booted
    and driven to the injection once (tests/twin_fanout.py), made once per test run."""
    from conftest import once_per_run
    from host.tools.twin import TwinOptions
    from twin_fanout import fan_out

    def make(_folder):
        return fan_out(TwinOptions(scenario="l-curves", controller="lqr", feedback="ekf",
                                   elf=str(image), seconds=_fanned_out_seconds()),
                       LATCHING_KINDS, T_INJECT)

    return once_per_run(tmp_path_factory, "fault-injection-runs", make)[1]


@pytest.mark.twin
@pytest.mark.slow
@pytest.mark.parametrize("kind", LATCHING_KINDS)
def test_injected_fault_is_detected_and_the_robot_stops(latching_runs, kind):
    from host.core.enums import APP_RUNNING
    from host.twin.inject import REGISTRY

    bound = REGISTRY[kind].detect_within_s
    run = latching_runs[kind]
    m = run.metrics
    k0 = int(round(T_INJECT / run.imu_dt_s))
    rec = run.rec
    # a healthy run up to the injection, the wheels turning
    assert np.all(rec["faults"][:k0] == 0) and np.all(rec["state"][:k0] == APP_RUNNING)
    assert np.any(rec["wheel_rad_s"][k0 - 5:k0] != 0)
    (j,) = m["injections"]
    assert j["kind"] == kind and j["t_s"] == T_INJECT
    assert j["detected_s"] is not None, j
    assert j["detected_s"] - T_INJECT <= bound + 1e-9, j
    assert j["fault"], j
    assert j["stopped_s"] is not None and j["stopped_s"] - j["detected_s"] <= 0.1 + 1e-9, j
    assert j["max_excursion_m"] <= 0.3, j
    # and stays latched to the end: state FAULT, both commands zero
    kd = int(round(j["detected_s"] / run.imu_dt_s))
    assert np.all(rec["faults"][kd:] != 0) and np.all(rec["state"][kd:] == 3)


@pytest.mark.twin
@pytest.mark.slow
def test_the_forked_runs_are_the_same_run_until_the_injection(latching_runs, image):
    """tests/twin_fanout.py: every kind's run is the first kind's up to the injection, and the
    first kind's whole run is what an unforked `twin --inject` run gives, bit for bit."""
    from host.tools.twin import TwinOptions, closed_loop

    first, *rest = LATCHING_KINDS
    base = latching_runs[first]
    k0 = int(round(T_INJECT / base.imu_dt_s))
    for kind in rest:
        other = latching_runs[kind].rec
        assert len(other) == len(base.rec)
        assert other[:k0].tobytes() == base.rec[:k0].tobytes(), kind
        assert other[k0 + 5:].tobytes() != base.rec[k0 + 5:].tobytes(), kind   # its own fault
    kind = rest[-1]                 # a child's run against a plain one
    m, res, _ = closed_loop(TwinOptions(scenario="l-curves", controller="lqr", feedback="ekf",
                                        elf=str(image), seconds=_fanned_out_seconds(),
                                        inject=[f"{kind}@{T_INJECT}"]))
    assert res.rec.tobytes() == latching_runs[kind].rec.tobytes()
    assert m["injections"] == latching_runs[kind].metrics["injections"]


@pytest.mark.twin
@pytest.mark.slow
def test_a_hung_main_loop_resets_the_mcu_which_comes_back_idle(image):
    """loop-hang: fw_app_tick stops completing; the WDOG resets the MCU within its time-out,
    the wheels are zero from then on, and the image boots again IDLE with no fault, its reset
    cause (RCM) WDOG."""
    from host.core.enums import APP_IDLE
    from host.tools.twin import TwinOptions, closed_loop

    secs = T_INJECT + 3.5                       # the reboot with the HC-06 probe takes ~2.5 s
    m, res, app = closed_loop(TwinOptions(scenario="l-curves", controller="lqr", feedback="ekf",
                                          elf=str(image), seconds=secs,
                                          inject=[f"loop-hang@{T_INJECT}"]))
    (j,) = m["injections"]
    assert j["fault"] == ["MCU_RESET"] and j["detected_s"] - T_INJECT <= 0.5, j
    assert j["stopped_s"] is not None and j["stopped_s"] - j["detected_s"] <= 0.1 + 1e-9, j
    assert j["max_excursion_m"] <= 0.3, j
    assert len(app.reset_ks) == 1 and not app.rebooting, "the image did not boot again"
    assert "WDOG" in app.board.m.resets[-1][1]
    assert res.rec["state"][-1] == APP_IDLE and res.rec["faults"][-1] == 0
    assert app.board.m.violations == []         # the image did nothing the chip would refuse


@pytest.mark.twin
@pytest.mark.slow
def test_a_replayed_start_is_refused_and_the_robot_stays_stopped(image):
    """replay-start: a START captured from the link, sent again after a STOP, gets ACK status
    AUTH; the wheels stay zero and the image never runs again."""
    from host.core.enums import APP_RUNNING
    from host.tools.twin import TwinOptions, closed_loop

    m, res, app = closed_loop(TwinOptions(scenario="l-curves", controller="lqr", feedback="ekf",
                                          elf=str(image), seconds=T_INJECT + 1.0,
                                          inject=[f"replay-start@{T_INJECT}"]))
    (j,) = m["injections"]
    assert j["fault"] == ["AUTH"] and j["detected_s"] - T_INJECT <= 0.5, j
    assert j["stopped_s"] is not None and j["stopped_s"] - j["detected_s"] <= 0.1 + 1e-9, j
    assert j["max_excursion_m"] <= 0.3, j
    kd = int(round(j["detected_s"] / res.cfg.imu_dt_s))
    assert not np.any(res.rec["state"][kd + 1:] == APP_RUNNING)
