"""Fault injection into a running board twin (`python -m host twin ... --inject KIND@SECONDS`).

The registry maps a kind name to the function that applies it to the running twin
(host.twin.app.TwinApp, with its Board and device models) once, between two 50 Hz ticks, when
the run time (s after START, the trajectory's clock) reaches the injection's t_s. The fault then
stays for the rest of the run, as a broken cable or a failed part would. The image is never
touched: every kind acts on what the image reads (sensor registers, encoder inputs, the motor
driver's replies, the link) or on the emulated CPU, so what is measured is the unchanged image's
reaction.

    inj = parse("gyro-stuck@4")            # UserError on a bad KIND@SECONDS
    inj = Injector(app, [inj])             # app: a TwinApp, before the run
    ... runner.simulate(..., app=app) ...  # TwinApp.step calls inj.before_tick(k)
    report(res, inj.injections)            # the --json "injections" list

A kind's function gets (app, injection) and may keep per-run state in injection.state. The
sensor and encoder kinds are below; the motor driver's and the MCU's are in faults_mcu.py, the
link's (replay-start) in faults_link.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from host.errors import UserError


@dataclass(frozen=True)
class Kind:
    name: str
    doc: str                                    # one line for --help and the docs
    apply: Callable                             # apply(app, injection) -> None
    detect_within_s: float = 0.5                # the Done-when bound of issue 20
    implemented: bool = True


REGISTRY: dict[str, Kind] = {}


def register(name: str, doc: str, *, detect_within_s: float = 0.5, replace: bool = False):
    """Decorator: fn(app, injection) applies the fault `name` to a running TwinApp."""
    def deco(fn):
        if name in REGISTRY and REGISTRY[name].implemented and not replace:
            raise ValueError(f"injection kind {name!r} registered twice")
        REGISTRY[name] = Kind(name, doc, fn, detect_within_s)
        return fn
    return deco


def kind_names() -> tuple[str, ...]:
    return tuple(REGISTRY)


def implemented_kinds() -> tuple[str, ...]:
    return tuple(k for k, v in REGISTRY.items() if v.implemented)


@dataclass
class Injection:
    kind: str
    t_s: float                                  # run time of the injection (s after START)
    applied_k: int | None = None                # sample index it took effect before
    state: dict = field(default_factory=dict)

    def due(self, k: int, dt_s: float) -> bool:
        """Whether sample k (run time k * dt_s) is at or past the injection's time."""
        return k * dt_s >= self.t_s - 1e-9


def parse(spec: str) -> Injection:
    """'KIND@SECONDS' -> Injection; UserError with the valid kinds on a mistake."""
    kind, sep, t = str(spec).partition("@")
    kind = kind.strip()
    if not sep or not kind:
        raise UserError(f"--inject {spec!r}: expected KIND@SECONDS, e.g. gyro-stuck@4 "
                        f"(kinds: {', '.join(kind_names())})")
    if kind not in REGISTRY:
        raise UserError(f"--inject {spec!r}: unknown kind {kind!r} "
                        f"(kinds: {', '.join(kind_names())})")
    try:
        t_s = float(t)
    except ValueError:
        raise UserError(f"--inject {spec!r}: {t!r} is not a time in seconds") from None
    if not (math.isfinite(t_s) and t_s >= 0.0):
        raise UserError(f"--inject {spec!r}: the time must be finite and >= 0 s, got {t}")
    return Injection(kind, t_s)


def require_implemented(inj: Injection) -> None:
    """UserError for a registered kind whose model is not in this tree yet."""
    if not REGISTRY[inj.kind].implemented:
        REGISTRY[inj.kind].apply(None, inj)


class Injector:
    """Applies the injections to a TwinApp as its run time passes them."""

    def __init__(self, app, injections, dt_s: float | None = None):
        self.app = app
        self.injections = sorted(injections, key=lambda i: i.t_s)
        self.dt_s = float(dt_s if dt_s is not None else app.params.imu_dt_s)
        for inj in self.injections:
            require_implemented(inj)                        # raises before the run starts
        app.pre_tick.append(self.before_tick)

    def before_tick(self, k: int) -> None:
        """Called by TwinApp.step before sample k (run time k * dt) reaches the image."""
        for inj in self.injections:
            if inj.applied_k is None and inj.due(k, self.dt_s):
                REGISTRY[inj.kind].apply(self.app, inj)
                inj.applied_k = k


# -- measurement ------------------------------------------------------------------------------
def _fault_names(bits: int) -> list[str]:
    from host.core.enums import FAULTS

    return [name for i, (name, _doc) in enumerate(FAULTS) if bits >> i & 1]


def measure(rec, truth, dt_s: float, inj: Injection, reset_ks=()) -> dict:
    """One `injections` object of twin --json from the run's records (host.core OUTPUT_DTYPE,
    wheel_rad_s = what the motor driver drives) and the true poses.

    detected_s: run time of the first tick after t_s with a fault bit latched that was not
    latched just before t_s; fault: the names latched at that tick; stopped_s: the first tick
    from which both wheel commands are zero until the end of the run; max_excursion_m: the
    largest distance between the true position and the reference from t_s on, the reference
    being the image's own (pose_ref) while it runs and held where it was when it stopped. A
    reset of the MCU (reset_ks: the samples at which the twin saw one, its WDOG) that comes
    before any such fault is the detection: fault ["MCU_RESET"]."""
    n = len(rec)
    k0 = inj.applied_k if inj.applied_k is not None else int(math.ceil(inj.t_s / dt_s - 1e-9))
    out = {"kind": inj.kind, "t_s": inj.t_s, "detected_s": None, "fault": [], "stopped_s": None,
           "max_excursion_m": None}
    if k0 >= n:
        return out
    faults = rec["faults"].astype(np.int64)
    before = int(faults[k0 - 1]) if k0 > 0 else 0
    new = np.nonzero((faults[k0:] & ~before) != 0)[0]
    if inj.state.get("refused"):
        # a refused command latches nothing: the refusal itself, at once, is the detection
        out["detected_s"] = round(k0 * dt_s, 6)
        out["fault"] = ["AUTH"]
    kr = min((k for k in reset_ks if k >= k0), default=None)
    if out["detected_s"] is not None:
        pass
    elif len(new) and (kr is None or k0 + int(new[0]) <= kr):
        kd = k0 + int(new[0])
        out["detected_s"] = round(kd * dt_s, 6)
        out["fault"] = _fault_names(int(faults[kd]))
    elif kr is not None:
        out["detected_s"] = round(kr * dt_s, 6)
        out["fault"] = ["MCU_RESET"]
    wz = np.all(rec["wheel_rad_s"] == 0, axis=1)
    if wz[-1]:
        nz = np.nonzero(~wz)[0]
        ks = int(nz[-1]) + 1 if len(nz) else 0
        out["stopped_s"] = round(max(ks, k0) * dt_s, 6)
    ref = rec["pose_ref"][:, :2].astype(float).copy()
    from host.core.enums import APP_RUNNING

    running = rec["state"] == APP_RUNNING
    last = None
    for k in range(n):
        if running[k]:
            last = ref[k].copy()
        elif last is not None:
            ref[k] = last
    d = np.hypot(truth[k0:, 0] - ref[k0:, 0], truth[k0:, 1] - ref[k0:, 1])
    out["max_excursion_m"] = round(float(np.max(d)), 4) if len(d) else None
    return out


def report(res, injections, reset_ks=()) -> list[dict]:
    dt = float(res.cfg.imu_dt_s)
    return [measure(res.rec, res.truth, dt, inj, reset_ks) for inj in injections]


# -- the sensor kinds (device models: host/twin/devices) --------------------------------------
@register("imu-frozen", "FXOS8700CQ and FXAS21002C output registers stop changing, data-ready "
          "still set (a hung sensor core behind a live I2C interface)")
def _imu_frozen(app, inj):
    app.board.fxos.fault = "frozen"
    app.board.fxas.fault = "frozen"


@register("gyro-stuck", "FXAS21002C reads full scale (0x7FFF) on all three axes")
def _gyro_stuck(app, inj):
    app.board.fxas.fault = "full-scale"


@register("accel-dead", "every FXOS8700CQ register reads 0xFF (accelerometer about 0 g, "
          "magnetometer -0.1 uT, WHO_AM_I 0xFF)")
def _accel_dead(app, inj):
    app.board.fxos.fault = "bus-ff"


@register("whoami", "FXAS21002C answers WHO_AM_I with 0x00 instead of 0xD7 (another part, or "
          "a reset part, at its address); its samples stay plausible")
def _whoami(app, inj):
    app.board.fxas.who_override = 0x00


@register("encoder-frozen", "the right encoder's edges stop reaching FTM2 (cable off) while the "
          "wheel turns", detect_within_s=1.0)
def _encoder_frozen(app, inj):
    app.board.enc_frozen[0] = True


@register("encoder-jump", "+20,000 counts on the right encoder at once (FTM2, a glitch "
          "burst), the count stays offset", detect_within_s=1.0)
def _encoder_jump(app, inj):
    app.board.ftm2.step(20000)


# the motor driver and the MCU (host/twin/faults_mcu.py: Roboteq model, WDOG + RCM)
from . import faults_mcu  # noqa: E402  (after register is defined)

faults_mcu.register_into(register)
@register("replay-start", "a START captured from the link is sent again after a STOP (a "
          "stranger in radio range): the firmware must refuse it (ACK status AUTH)")
def _replay_start(app, inj):
    from .faults_link import replay_start

    inj.state.update(replay_start(app.link))


def describe(j: dict) -> str:
    """One line of the text summary for a measured injection."""
    def s(v):
        return "never" if v is None else f"{v:.2f} s"
    lat = "" if j["detected_s"] is None else f" (+{j['detected_s'] - j['t_s']:.2f} s)"
    faults = ", ".join(j["fault"]) or "none"
    exc = "n/a" if j["max_excursion_m"] is None else f"{j['max_excursion_m']:.3f} m"
    return (f"inject {j['kind']} at {j['t_s']:.2f} s: detected {s(j['detected_s'])}{lat}, "
            f"faults {faults}, wheels stopped {s(j['stopped_s'])}, max excursion {exc}")
