"""Load and validate codegen/robot.toml, the one config file, into frozen dataclasses.

Every key the design uses is checked here, so a mistake surfaces as one
``ConfigError("<dotted.key>: <problem>")`` before any design or rendering runs. Unknown
top-level tables (``[sim]``, ``[motor]``, ``[board]``, ``[link]`` ...) belong to other parts of the
toolchain and are kept, unvalidated, in ``Config.tables``; unknown keys inside the tables this
module owns are rejected (they are almost always typos).

The ``require_*`` helpers are public so other sections' validators (the host simulation, the
board) report errors in the same style::

    from codegen.config import load_toml, require_table, require_number
    data, _ = load_toml(path)
    sim = require_table(data, "sim")
    dt = require_number(sim, "dt_s", "sim", exclusive_minimum=0.0)
"""
from __future__ import annotations

import hashlib
import json
import math
import pickle
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import ConfigError
from .tomlcompat import tomllib

DEFAULT_CONFIG = Path(__file__).resolve().parent / "robot.toml"

# The working folder of `nwmr init` (./robot.toml, ./generated/): codegen/workdir.py.
from .workdir import WORKING_CONFIG, default_out, working_config  # noqa: E402,F401

# The core's enums and capacities: one definition (codegen/enums.py, rendered into core_enums.h).
from .enums import ACCEL_ZVU_MAX, CONTROLLERS, FEEDBACKS, TRAJ_MAX_SEGMENTS  # noqa: E402

KF_MODES = ("steady", "recursive")
# CONTROLLERS / FEEDBACKS index = FIRMWARE_DEFAULT_CONTROLLER / _FEEDBACK value; "truth" is
# never a default
DEFAULT_FEEDBACKS = tuple(f for f in FEEDBACKS if f != "truth")

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


# --------------------------------------------------------------------------------------------
# helpers (public)
# --------------------------------------------------------------------------------------------

def dotted(where: str, key: str | int) -> str:
    """Join a table path and a key: ``dotted("lqr", "q_diag") == "lqr.q_diag"``; an int key is
    a list index: ``dotted("lqr.q_diag", 1) == "lqr.q_diag[1]"``."""
    if isinstance(key, int):
        return f"{where}[{key}]"
    return f"{where}.{key}" if where else key


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "a list"
    return type(value).__name__


def _show(value: Any, limit: int = 60) -> str:
    """repr of a config value for an error line, cut to ``limit`` characters (a huge integer,
    a long string or a deeply nested list stays one short line)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**limit:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _get(table: Mapping, key: str, where: str) -> Any:
    if not isinstance(table, Mapping):
        raise ConfigError(where, f"must be a table, got {_type_name(table)}")
    if key not in table:
        raise ConfigError(dotted(where, key), "missing key")
    return table[key]


def check_number(value: Any, name: str, *, minimum: float | None = None,
                 exclusive_minimum: float | None = None, maximum: float | None = None,
                 exclusive_maximum: float | None = None) -> float:
    """Check that ``value`` is a finite real number (TOML int or float, not a bool) within the
    bounds; ``name`` is the dotted key used in the error. Returns it as a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(name, f"must be a number, got {_type_name(value)}")
    try:
        x = float(value)
    except OverflowError:           # a TOML integer beyond the float range, e.g. 10**400
        raise ConfigError(name, f"must be a finite number, got an integer of "
                          f"{len(str(abs(value)))} digits") from None
    if not math.isfinite(x):
        raise ConfigError(name, f"must be finite, got {_show(value)}")
    if minimum is not None and x < minimum:
        raise ConfigError(name, f"must be >= {minimum:g}, got {_show(value)}")
    if exclusive_minimum is not None and x <= exclusive_minimum:
        raise ConfigError(name, f"must be > {exclusive_minimum:g}, got {_show(value)}")
    if maximum is not None and x > maximum:
        raise ConfigError(name, f"must be <= {maximum:g}, got {_show(value)}")
    if exclusive_maximum is not None and x >= exclusive_maximum:
        raise ConfigError(name, f"must be < {exclusive_maximum:g}, got {_show(value)}")
    return x


def require_table(table: Mapping, key: str, where: str = "") -> Mapping:
    """``table[key]`` as a table (TOML ``[section]`` or inline table)."""
    value = _get(table, key, where)
    if not isinstance(value, Mapping):
        raise ConfigError(dotted(where, key), f"must be a table, got {_type_name(value)}")
    return value


def require_number(table: Mapping, key: str, where: str = "", **bounds: float) -> float:
    """``table[key]`` as a finite float; bounds as in :func:`check_number`."""
    return check_number(_get(table, key, where), dotted(where, key), **bounds)


def require_int(table: Mapping, key: str, where: str = "", *, minimum: int | None = None,
                maximum: int | None = None) -> int:
    """``table[key]`` as an int (a TOML integer; ``1200.0`` is refused)."""
    name = dotted(where, key)
    value = _get(table, key, where)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(name, f"must be an integer, got {_type_name(value)} {_show(value)}")
    if minimum is not None and value < minimum:
        raise ConfigError(name, f"must be >= {minimum}, got {_show(value)}")
    if maximum is not None and value > maximum:
        raise ConfigError(name, f"must be <= {maximum}, got {_show(value)}")
    return value


def require_bool(table: Mapping, key: str, where: str = "") -> bool:
    """``table[key]`` as a bool (TOML ``true``/``false``)."""
    value = _get(table, key, where)
    if not isinstance(value, bool):
        raise ConfigError(dotted(where, key), f"must be true or false, got {_show(value)}")
    return value


def require_string(table: Mapping, key: str, where: str = "",
                   choices: Sequence[str] | None = None) -> str:
    """``table[key]`` as a string, optionally one of ``choices``."""
    name = dotted(where, key)
    value = _get(table, key, where)
    if not isinstance(value, str):
        raise ConfigError(name, f"must be a string, got {_type_name(value)}")
    if choices is not None and value not in choices:
        raise ConfigError(name, f"must be one of {', '.join(map(repr, choices))}, got "
                          f"{_show(value)}")
    return value


def require_list(table: Mapping, key: str, where: str = "", *, length: int | None = None,
                 min_length: int | None = None, max_length: int | None = None) -> list:
    """``table[key]`` as a list with the given length constraints (items unchecked)."""
    name = dotted(where, key)
    value = _get(table, key, where)
    if not isinstance(value, list):
        raise ConfigError(name, f"must be a list, got {_type_name(value)}")
    if length is not None and len(value) != length:
        raise ConfigError(name, f"must have {length} entries, got {len(value)}")
    if min_length is not None and len(value) < min_length:
        raise ConfigError(name, f"must have at least {min_length} entries, got {len(value)}")
    if max_length is not None and len(value) > max_length:
        raise ConfigError(name, f"must have at most {max_length} entries, got {len(value)}")
    return value


def require_number_list(table: Mapping, key: str, where: str = "", *, length: int | None = None,
                        **bounds: float) -> tuple[float, ...]:
    """``table[key]`` as a tuple of floats; every entry checked with ``bounds``."""
    items = require_list(table, key, where, length=length)
    name = dotted(where, key)
    return tuple(check_number(v, dotted(name, i), **bounds) for i, v in enumerate(items))


def require_matrix(table: Mapping, key: str, where: str, rows: int, cols: int
                   ) -> tuple[tuple[float, ...], ...]:
    """``table[key]`` as a rows x cols nested list of floats (row-major)."""
    items = require_list(table, key, where, length=rows)
    name = dotted(where, key)
    out = []
    for i, row in enumerate(items):
        if not isinstance(row, list):
            raise ConfigError(dotted(name, i), f"must be a list of {cols} numbers, got "
                              f"{_type_name(row)}")
        if len(row) != cols:
            raise ConfigError(dotted(name, i), f"must have {cols} entries, got {len(row)}")
        out.append(tuple(check_number(v, f"{name}[{i}][{j}]") for j, v in enumerate(row)))
    return tuple(out)


def reject_unknown(table: Mapping, allowed: Sequence[str], where: str) -> None:
    """Refuse keys not in ``allowed`` (typos would otherwise be silently ignored)."""
    for key in table:
        if key not in allowed:
            raise ConfigError(dotted(where, key), f"unknown key (expected one of "
                              f"{', '.join(allowed)})")


def read_tables(path: str | Path | None = None) -> dict:
    """The config's TOML tables, unvalidated: the one reader of the file for every layer (the
    link settings, the board twin, the monitor, the design; #12 "one config loader"). A copy
    of load_toml's (parsed once per file content in a process). ConfigError (naming the file)
    for an unreadable file or invalid TOML, as load_config."""
    return load_toml(Path(path) if path is not None else DEFAULT_CONFIG)[0]


def load_toml(path: str | Path) -> tuple[dict, bytes]:
    """Read and parse a TOML file; returns (data, raw bytes). An unreadable file or a TOML
    syntax error becomes a ConfigError naming the file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(str(p), f"cannot read config: {exc.strerror or exc}") from None
    hit = _PARSED.get(raw)
    if hit is not None:
        return pickle.loads(hit), raw
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(str(p), "config is not UTF-8 text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), f"invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(str(p), "invalid TOML: arrays or tables nested too deeply") from None
    except ValueError as exc:       # e.g. an integer of more than 4300 digits
        why = ("an integer with more than 4300 digits" if "integer string conversion" in str(exc)
               else str(exc))
        raise ConfigError(str(p), f"invalid TOML: {why}") from None
    if len(_PARSED) >= 16:
        _PARSED.pop(next(iter(_PARSED)))
    _PARSED[raw] = pickle.dumps(data)
    return data, raw


#: Parsed TOML by the file's bytes, pickled: each caller gets its own copy, much cheaper than
#: the parse (a report or a sweep loads the same config hundreds of times; read_tables too).
_PARSED: dict[bytes, bytes] = {}


# --------------------------------------------------------------------------------------------
# physical ranges (one table)
# --------------------------------------------------------------------------------------------

#: Smallest positive normal and largest finite float32: every number rendered into a header
#: must be 0 or have a magnitude in [FLT_MIN, FLT_MAX], else it would become 0.0f or inf.
FLT_MIN = 1.1754943508222875e-38
FLT_MAX = 3.4028234663852886e38

#: Full scales of the IMU (shared hardware-notes.md 4, 5): FXOS8700CQ accelerometer +-8 g at its
#: widest setting, magnetometer +-1200 uT; FXAS21002C gyroscope +-2000 dps at its widest.
ACCEL_FULL_SCALE_M_S2 = 8.0 * 9.80665
GYRO_FULL_SCALE_RAD_S = 2000.0 * math.pi / 180.0
MAG_FULL_SCALE_UT = 1200.0


@dataclass(frozen=True)
class Range:
    """Physical range of a config key: ``lo <= x <= hi`` (``magnitude``: ``lo <= |x| <= hi``,
    for signed keys that must not be zero). ``unit`` is printed after the numbers."""
    lo: float
    hi: float
    unit: str
    why: str
    magnitude: bool = False

    def text(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        if self.magnitude:
            return f"+-({self.lo:g} .. {self.hi:g}){u}"
        return f"{self.lo:g} .. {self.hi:g}{u}"

    def contains(self, x: float) -> bool:
        return self.lo <= (abs(x) if self.magnitude else x) <= self.hi


_VAR = Range(0.0, 1e4, "", "a variance in the squared unit of its state (0 allowed)")
_VAR_MEAS = Range(1e-12, 1e4, "", "a measurement variance (R must be positive definite)")
#: Longest segment (a line is timed by line_m / |v_m_s|), s: keeps the float32 trajectory clock
#: of the core resolving a 20 ms tick over a whole 32-segment trajectory.
MAX_SEGMENT_S = 3600.0

from .protocol import COMMAND_LIMITS as _CAL_LIMITS  # noqa: E402  (the firmware's own bounds)

#: [limits] defaults of the command bounds (issue 20): a config without the keys gets these.
DEFAULT_ARENA_HALF_M = 50.0
DEFAULT_LONGEST_RUN_S = 3600.0

#: The one table of physical ranges of the keys this module validates. Key patterns: ``*`` is
#: any trajectory name, ``[i]`` any list index (each entry is checked). In the config reference
#: (``python -m codegen --ranges``, docs/config.md: KEY_DOCS below); codegen/README.md carries
#: this table alone (physical_ranges_markdown; a test compares).
RANGES: dict[str, Range] = {
    "robot.wheel_base_m": Range(0.01, 10.0, "m", "wheel separation of a wheeled robot"),
    "robot.wheel_radius_m": Range(0.005, 2.0, "m", "wheel radius"),
    "robot.encoder_ppr": Range(1, 100000, "pulses/rev", "encoder resolution"),
    "robot.gravity_m_s2": Range(9.5, 10.0, "m/s^2", "g at the Earth's surface (9.78-9.83)"),
    "rates.imu_dt_s": Range(0.00125, 1.0, "s",
                            "800 Hz (fastest FXOS8700CQ/FXAS21002C rate) to 1 Hz"),
    "rates.control_dt_s": Range(0.00125, 10.0, "s", "control period"),
    "limits.v_max_m_s": Range(0.01, 5.0, "m/s", "speed limit of a floor robot"),
    "limits.w_max_rad_s": Range(0.01, 20.0, "rad/s", "turn-rate limit"),
    "limits.arena_half_m": Range(0.5, 1e4, "m", "half side of the square, centred on the origin, "
                                 "where poses (trajectory starts, REINIT) may lie"),
    "limits.longest_run_s": Range(1.0, 86400.0, "s", "longest trajectory (sum of its segment "
                                  "durations; also the longest spin): up to a day"),
    "lqr.q_diag[i]": Range(0.0, 1e6, "", "LQR state weight"),
    "lqr.r_diag[i]": Range(1e-6, 1e6, "", "LQR input weight"),
    "lqr.v_r_m_s": Range(-5.0, 5.0, "m/s", "operating-point speed"),
    "lqr.w_r_rad_s": Range(-20.0, 20.0, "rad/s", "operating-point turn rate"),
    "lqr.schedule_v_min_m_s": Range(1e-3, 5.0, "m/s", "lowest speed of the gain schedule"),
    "lqr.schedule_drive_lag_s": Range(0.0, 10.0, "s",
                                      "the schedule design's wheel-speed lag (0: none)"),
    "motor.speed_lag_s": Range(0.0, 10.0, "s", "first-order lag of the wheel speed behind "
                               "its command (0: none)"),
    "mpc.q_diag[i]": Range(0.0, 1e6, "", "MPC weight on e_x, e_y (1/m^2), e_phi (1/rad^2)"),
    "mpc.r_diag[i]": Range(1e-6, 1e6, "", "MPC weight on the command minus the reference"),
    "mpc.rho": Range(1e-4, 1e4, "", "ADMM penalty (the solution does not depend on it)"),
    "mpc.tol": Range(1e-7, 1.0, "m/s, rad/s", "ADMM residual at which a solve stops"),
    "mpc.terminal_v_min_m_s": Range(1e-3, 5.0, "m/s", "lowest speed of the terminal-cost table"),
    "klancar.zeta": Range(0.01, 10.0, "", "damping ratio"),
    "klancar.g": Range(0.001, 1e4, "", "gain g of (3.16)"),
    "yaw_kf.q": _VAR, "yaw_kf.r": _VAR_MEAS, "yaw_kf.p0_diag[i]": _VAR,
    "tilt_kf.q": _VAR, "tilt_kf.r_diag[i]": _VAR_MEAS, "tilt_kf.p0_diag[i]": _VAR,
    "tilt_kf.accel_reject_m_s2": Range(0.0, ACCEL_FULL_SCALE_M_S2, "m/s^2",
                                       "0 (off) to the accelerometer full scale"),
    "tilt_kf.accel_recovery_s": Range(0.001, 3600.0, "s",
                                      "gate time-out: a few samples to an hour"),
    "accel_kf.q": _VAR, "accel_kf.r": _VAR_MEAS, "accel_kf.p0_diag[i]": _VAR,
    "accel_kf.discriminator_m_s2": Range(0.0, ACCEL_FULL_SCALE_M_S2, "m/s^2",
                                         "up to the accelerometer full scale (8 g)"),
    "accel_kf.zvu_buffer": Range(1, ACCEL_ZVU_MAX, "samples", "ACCEL_ZVU_MAX of the core"),
    "calibration.accel_offset_m_s2[i]": Range(-_CAL_LIMITS["ACCEL_OFFSET_M_S2"],
                                              _CAL_LIMITS["ACCEL_OFFSET_M_S2"], "m/s^2",
                                              "2 x the FXOS8700CQ zero-g offset tolerance "
                                              "(+-30 mg); what SET_CALIBRATION accepts"),
    "calibration.gyro_offset_rad_s[i]": Range(-_CAL_LIMITS["GYRO_OFFSET_RAD_S"],
                                              _CAL_LIMITS["GYRO_OFFSET_RAD_S"], "rad/s",
                                              "2 x the FXAS21002C zero-rate offset tolerance "
                                              "(+-25 dps); what SET_CALIBRATION accepts"),
    "calibration.mag_hard_iron[i]": Range(-MAG_FULL_SCALE_UT, MAG_FULL_SCALE_UT, "uT",
                                          "FXOS8700CQ magnetometer range, +-1200 uT"),
    "calibration.mag_soft_iron_inv[i][j]": Range(-10.0, 10.0, "", "W^-1 entry (det W = 1 fits "
                                                 "give entries near 1)"),
    "calibration.mag_heading_offset_rad": Range(-2.0 * math.pi, 2.0 * math.pi, "rad",
                                                "one turn either way"),
    "trajectories.*.v_m_s": Range(0.001, 5.0, "m/s", "reference speed (sign: direction; also "
                                  "<= limits.v_max_m_s)", magnitude=True),
    "trajectories.*.start[0]": Range(-1e4, 1e4, "m", "start x"),
    "trajectories.*.start[1]": Range(-1e4, 1e4, "m", "start y"),
    "trajectories.*.start[2]": Range(-2.0 * math.pi, 2.0 * math.pi, "rad", "start heading"),
    "trajectories.*.segments[i].line_m": Range(0.001, 1e4, "m", "line length (and at most "
                                               f"{MAX_SEGMENT_S:g} s at v_m_s)"),
    "trajectories.*.segments[i].arc_s": Range(0.001, MAX_SEGMENT_S, "s", "arc duration"),
    "trajectories.*.segments[i].w_rad_s": Range(-20.0, 20.0, "rad/s", "arc turn rate (also "
                                                "<= limits.w_max_rad_s)"),
    "trajectories.*.segments[i].turn_rad": Range(-2.0 * math.pi, 2.0 * math.pi, "rad",
                                                 "heading step"),
}


def check_range(x: Any, name: str, key: str) -> Any:
    """Check the number ``x`` of the dotted key ``name`` against ``RANGES[key]`` and the float32
    range; returns it. One line on failure: the key, the value and the range."""
    rng = RANGES[key] if key in RANGES else RANGES[_range_key(key)]
    if x != 0.0 and not FLT_MIN <= abs(x) <= FLT_MAX:
        raise ConfigError(name, f"{x!r} is outside the float32 range (0 or {FLT_MIN:.3g} .. "
                          f"{FLT_MAX:.3g} in magnitude); physical range {rng.text()}")
    if not rng.contains(x):
        unit = f" {rng.unit}" if rng.unit else ""
        shown = f"{x:g}" if isinstance(x, float) else (str(x) if abs(x) < 10**30 else
                                                       f"an integer of {len(str(abs(x)))} digits")
        raise ConfigError(name, f"{shown}{unit} is outside the physical range {rng.text()} "
                          f"({rng.why})")
    return x


def _range_key(name: str) -> str:
    """Dotted key -> its RANGES pattern: list indices become [i] ([i][j] for a matrix)."""
    key = re.sub(r"\[\d+\]\[\d+\]", "[i][j]", name)
    return re.sub(r"\[\d+\]", "[i]", key)


def _ranged(table: Mapping, key: str, where: str, **bounds: float) -> float:
    """:func:`require_number` (with ``bounds``), then the physical range of RANGES."""
    name = dotted(where, key)
    return check_range(require_number(table, key, where, **bounds), name, name)


def _ranged_int(table: Mapping, key: str, where: str, **bounds: int) -> int:
    name = dotted(where, key)
    value = require_int(table, key, where, **bounds)
    check_range(value, name, name)      # an int: compared exactly, never converted to float
    return value


def _ranged_list(values: Sequence[float], name: str) -> tuple[float, ...]:
    """Each entry of a checked number list against the range of ``name[i]``."""
    return tuple(check_range(x, dotted(name, i), _range_key(dotted(name, i)))
                 for i, x in enumerate(values))


# --------------------------------------------------------------------------------------------
# dataclasses
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RobotCfg:
    wheel_base_m: float
    wheel_radius_m: float
    encoder_ppr: int
    encoder_quadrature: int
    gravity_m_s2: float

    @property
    def counts_per_rev(self) -> int:
        return self.encoder_ppr * self.encoder_quadrature


@dataclass(frozen=True)
class RatesCfg:
    imu_dt_s: float
    control_dt_s: float
    decimation: int             # control_dt_s / imu_dt_s, validated to be an integer


@dataclass(frozen=True)
class LimitsCfg:
    v_max_m_s: float
    w_max_rad_s: float
    arena_half_m: float = DEFAULT_ARENA_HALF_M
    longest_run_s: float = DEFAULT_LONGEST_RUN_S


@dataclass(frozen=True)
class LqrCfg:
    q_diag: tuple[float, float, float]
    r_diag: tuple[float, float]
    v_r_m_s: float
    w_r_rad_s: float
    discrete: bool
    # gain scheduling over (v_r, w_r) (codegen/lqr.design_schedule); optional keys, off by default
    schedule: bool = False
    schedule_v_min_m_s: float = 0.02
    schedule_v_points: int = 5
    schedule_w_points: int = 9
    # false: every w_r column holds the w_r = 0 design of its v_r (schedule over speed only);
    # true: each grid point designed at its own (v_r, w_r) (the LTI model of an endless arc)
    schedule_w: bool = False
    # weights of the schedule above v_r_m_s: "none" = Q at every speed, "distance" = Q (v_r /
    # v_r_m_s)^2 (the same loop per metre of path at every speed), "lateral" = only alpha_y and
    # alpha_phi scaled so (the along-track loop as designed; codegen/lqr.py LqrSchedule)
    schedule_scale: str = "none"
    # the design's model of the wheel-speed lag (s): > 0 designs the gains above v_r_m_s on the
    # sampled model with that first-order lag (lqr.lag_aware_gain); 0 = the plain LQR
    schedule_drive_lag_s: float = 0.0


SCHEDULE_SCALES = ("none", "distance", "lateral")


#: control.feedforward: "lag" feeds the reference's (v_r, w_r) forward by the drive's lag
#: (codegen/feedforward.py), "thesis" the plain (2.9)/(2.10) of now.
FEEDFORWARDS = ("lag", "thesis")


@dataclass(frozen=True)
class ControlCfg:
    """[control] and the drive figure it uses ([motor] speed_lag_s; the rest of [motor] is the
    board's, firmware/board/board_config.py)."""
    feedforward: str = "thesis"
    speed_lag_s: float = 0.0    # motor.speed_lag_s: the wheel speed's first-order lag


@dataclass(frozen=True)
class MpcCfg:
    """[mpc] (controller "mpc", codegen/mpc.py; optional: these defaults when absent)."""
    horizon_steps: int = 10             # N stages of rates.control_dt_s
    q_diag: tuple[float, float, float] = (1.0, 50.0, 0.0)
    r_diag: tuple[float, float] = (1.0, 1.0)
    rho: float = 1.0                    # ADMM penalty
    max_iter: int = 30                  # ADMM iterations at most per control step
    tol: float = 1e-4                   # ADMM stop: primal and dual residual (m/s, rad/s)
    terminal_v_min_m_s: float = 0.05    # terminal cost table over v_r: from here to v_max
    terminal_v_points: int = 5


#: capacity limits of the core's MPC (firmware/core/include/mpc.h sizes from mpc_params.h)
MPC_MAX_HORIZON = 40
MPC_MAX_ITER = 255
MPC_MAX_TERMINAL_POINTS = 16


@dataclass(frozen=True)
class KlancarCfg:
    zeta: float
    g: float


@dataclass(frozen=True)
class YawKfCfg:
    q: float
    r: float
    mode: str
    p0_diag: tuple[float, float]


@dataclass(frozen=True)
class TiltKfCfg:
    q: float
    r_diag: tuple[float, float]
    mode: str
    p0_diag: tuple[float, float, float, float]
    accel_reject_m_s2: float    # skip the accelerometer update above this gravity residual (0: never)
    accel_recovery_s: float     # ... but accept again after this long of consecutive skips


@dataclass(frozen=True)
class AccelKfCfg:
    q: float
    r: float
    discriminator_m_s2: float
    zvu_buffer: int
    p0_diag: tuple[float, float, float]


@dataclass(frozen=True)
class CalibrationCfg:
    accel_offset_m_s2: tuple[float, float, float]
    gyro_offset_rad_s: tuple[float, float, float]
    mag_hard_iron: tuple[float, float, float]
    mag_soft_iron_inv: tuple[tuple[float, float, float], ...]   # W^-1 of (4.30), 3x3
    mag_heading_offset_rad: float


@dataclass(frozen=True)
class SegmentCfg:
    """One raw config segment: kind is "line" (value = length m), "arc" (value = duration s,
    w_rad_s) or "turn" (value = heading change rad)."""
    kind: str
    value: float
    w_rad_s: float = 0.0


@dataclass(frozen=True)
class TrajectoryCfg:
    name: str                   # as in the config, e.g. "l-curves"
    ident: str                  # C identifier part, e.g. "L_CURVES"
    v_m_s: float
    start: tuple[float, float, float]
    segments: tuple[SegmentCfg, ...]


@dataclass(frozen=True)
class FirmwareCfg:
    default_trajectory: str
    default_controller: str
    default_feedback: str


@dataclass(frozen=True)
class Config:
    robot: RobotCfg
    rates: RatesCfg
    limits: LimitsCfg
    lqr: LqrCfg
    klancar: KlancarCfg
    yaw_kf: YawKfCfg
    tilt_kf: TiltKfCfg
    accel_kf: AccelKfCfg
    calibration: CalibrationCfg
    trajectories: tuple[TrajectoryCfg, ...]
    firmware: FirmwareCfg
    control: ControlCfg = ControlCfg()  # [control] + motor.speed_lag_s (optional: the thesis's)
    mpc: MpcCfg = MpcCfg()              # [mpc] (optional)
    source_name: str = "robot.toml"     # file name only: the banner must not depend on the path
    sha256: str = ""                    # of the canonical design tables (design_hash), full hex
    tables: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def input_hash(self) -> str:
        """First 16 hex digits of :func:`design_hash` (DESIGN_INPUT_HASH, the boot hash)."""
        return self.sha256[:16]

    def trajectory(self, name: str) -> TrajectoryCfg:
        for t in self.trajectories:
            if t.name == name:
                return t
        raise KeyError(name)


# --------------------------------------------------------------------------------------------
# section parsers
# --------------------------------------------------------------------------------------------

def _robot(data: Mapping) -> RobotCfg:
    t = require_table(data, "robot")
    reject_unknown(t, ("wheel_base_m", "wheel_radius_m", "encoder_ppr", "encoder_quadrature",
                       "gravity_m_s2"), "robot")
    quad = require_int(t, "encoder_quadrature", "robot")
    if quad not in (1, 2, 4):
        raise ConfigError("robot.encoder_quadrature", f"must be 1, 2 or 4, got {quad}")
    return RobotCfg(
        wheel_base_m=_ranged(t, "wheel_base_m", "robot", exclusive_minimum=0.0),
        wheel_radius_m=_ranged(t, "wheel_radius_m", "robot", exclusive_minimum=0.0),
        encoder_ppr=_ranged_int(t, "encoder_ppr", "robot", minimum=1),
        encoder_quadrature=quad,
        gravity_m_s2=_ranged(t, "gravity_m_s2", "robot", exclusive_minimum=0.0),
    )


def _rates(data: Mapping) -> RatesCfg:
    t = require_table(data, "rates")
    reject_unknown(t, ("imu_dt_s", "control_dt_s"), "rates")
    imu = _ranged(t, "imu_dt_s", "rates", exclusive_minimum=0.0)
    ctl = _ranged(t, "control_dt_s", "rates", exclusive_minimum=0.0)
    ratio = ctl / imu
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ConfigError("rates.control_dt_s", f"must be an integer multiple of rates.imu_dt_s "
                          f"({imu:g} s), got {ctl:g} s (ratio {ratio:.6g})")
    if n > 65535:
        raise ConfigError("rates.control_dt_s", f"decimation {n} does not fit uint16")
    return RatesCfg(imu_dt_s=imu, control_dt_s=ctl, decimation=int(n))


def _limits(data: Mapping) -> LimitsCfg:
    t = require_table(data, "limits")
    reject_unknown(t, ("v_max_m_s", "w_max_rad_s", "arena_half_m", "longest_run_s"), "limits")
    opt = {k: _ranged(t, k, "limits", exclusive_minimum=0.0)
           for k in ("arena_half_m", "longest_run_s") if k in t}
    return LimitsCfg(
        v_max_m_s=_ranged(t, "v_max_m_s", "limits", exclusive_minimum=0.0),
        w_max_rad_s=_ranged(t, "w_max_rad_s", "limits", exclusive_minimum=0.0),
        **opt,
    )


def _lqr(data: Mapping) -> LqrCfg:
    t = require_table(data, "lqr")
    # the optional schedule keys: read when present, else LqrCfg's own field defaults (written
    # there only)
    optional = {
        "schedule": lambda: require_bool(t, "schedule", "lqr"),
        "schedule_v_min_m_s": lambda: _ranged(t, "schedule_v_min_m_s", "lqr",
                                              exclusive_minimum=0.0),
        "schedule_v_points": lambda: require_int(t, "schedule_v_points", "lqr", minimum=2,
                                                 maximum=16),
        "schedule_w_points": lambda: require_int(t, "schedule_w_points", "lqr", minimum=2,
                                                 maximum=32),
        "schedule_w": lambda: require_bool(t, "schedule_w", "lqr"),
        "schedule_scale": lambda: require_string(t, "schedule_scale", "lqr", SCHEDULE_SCALES),
        "schedule_drive_lag_s": lambda: _ranged(t, "schedule_drive_lag_s", "lqr"),
    }
    reject_unknown(t, ("q_diag", "r_diag", "v_r_m_s", "w_r_rad_s", "discrete", *optional), "lqr")
    q = require_number_list(t, "q_diag", "lqr", length=3)
    for i, v in enumerate(q):
        if v < 0.0:
            raise ConfigError(f"lqr.q_diag[{i}]", f"Q must be positive semi-definite: diagonal "
                              f"entry {v:g} < 0")
    r = require_number_list(t, "r_diag", "lqr", length=2)
    for i, v in enumerate(r):
        if v <= 0.0:
            raise ConfigError(f"lqr.r_diag[{i}]", f"R must be positive definite: diagonal "
                              f"entry {v:g} <= 0")
    _ranged_list(q, "lqr.q_diag")
    _ranged_list(r, "lqr.r_diag")
    required = dict(q_diag=q, r_diag=r, v_r_m_s=_ranged(t, "v_r_m_s", "lqr"),
                    w_r_rad_s=_ranged(t, "w_r_rad_s", "lqr"),
                    discrete=require_bool(t, "discrete", "lqr"))
    return LqrCfg(**required, **{k: read() for k, read in optional.items() if k in t})


def _control(data: Mapping) -> ControlCfg:
    """[control] (optional; absent: the thesis's plain feedforward) and motor.speed_lag_s
    (optional, 0 when absent; the only [motor] key codegen reads)."""
    lag = 0.0
    motor = data.get("motor")
    if isinstance(motor, Mapping) and "speed_lag_s" in motor:
        lag = _ranged(motor, "speed_lag_s", "motor")
    if "control" not in data:
        return ControlCfg(speed_lag_s=lag)
    t = require_table(data, "control")
    reject_unknown(t, ("feedforward",), "control")
    ff = require_string(t, "feedforward", "control", FEEDFORWARDS) if "feedforward" in t \
        else "thesis"
    if ff == "lag" and "speed_lag_s" not in (motor or {}):
        raise ConfigError("control.feedforward", "'lag' needs motor.speed_lag_s (the wheel "
                          "speed's lag, s)")
    return ControlCfg(feedforward=ff, speed_lag_s=lag)


def _mpc(data: Mapping, limits: LimitsCfg) -> MpcCfg:
    if "mpc" not in data:
        return MpcCfg()
    t = require_table(data, "mpc")
    keys = ("horizon_steps", "q_diag", "r_diag", "rho", "max_iter", "tol", "terminal_v_min_m_s",
            "terminal_v_points")
    reject_unknown(t, keys, "mpc")
    d = MpcCfg()
    q = require_number_list(t, "q_diag", "mpc", length=3) if "q_diag" in t else d.q_diag
    r = require_number_list(t, "r_diag", "mpc", length=2) if "r_diag" in t else d.r_diag
    cfg = MpcCfg(
        horizon_steps=(require_int(t, "horizon_steps", "mpc", minimum=1, maximum=MPC_MAX_HORIZON)
                       if "horizon_steps" in t else d.horizon_steps),
        q_diag=_ranged_list(q, "mpc.q_diag"), r_diag=_ranged_list(r, "mpc.r_diag"),
        rho=_ranged(t, "rho", "mpc") if "rho" in t else d.rho,
        max_iter=(require_int(t, "max_iter", "mpc", minimum=1, maximum=MPC_MAX_ITER)
                  if "max_iter" in t else d.max_iter),
        tol=_ranged(t, "tol", "mpc") if "tol" in t else d.tol,
        terminal_v_min_m_s=(_ranged(t, "terminal_v_min_m_s", "mpc")
                            if "terminal_v_min_m_s" in t else d.terminal_v_min_m_s),
        terminal_v_points=(require_int(t, "terminal_v_points", "mpc", minimum=2,
                                       maximum=MPC_MAX_TERMINAL_POINTS)
                           if "terminal_v_points" in t else d.terminal_v_points))
    if cfg.terminal_v_min_m_s >= limits.v_max_m_s:
        raise ConfigError("mpc.terminal_v_min_m_s", f"must be below limits.v_max_m_s "
                          f"({limits.v_max_m_s:g} m/s)")
    return cfg


def _klancar(data: Mapping) -> KlancarCfg:
    t = require_table(data, "klancar")
    reject_unknown(t, ("zeta", "g"), "klancar")
    return KlancarCfg(zeta=_ranged(t, "zeta", "klancar", exclusive_minimum=0.0),
                      g=_ranged(t, "g", "klancar", exclusive_minimum=0.0))


def _variance(t: Mapping, key: str, where: str, *, strict: bool) -> float:
    name = dotted(where, key)
    x = require_number(t, key, where)
    if x < 0.0:
        raise ConfigError(name, f"a variance cannot be negative, got {x:g}")
    if strict and x == 0.0:
        raise ConfigError(name, "a measurement variance must be > 0 (R must be positive "
                          "definite)")
    return check_range(x, name, name)


def _variance_list(t: Mapping, key: str, where: str, length: int, *, strict: bool
                   ) -> tuple[float, ...]:
    name = dotted(where, key)
    vals = require_number_list(t, key, where, length=length)
    for i, x in enumerate(vals):
        if x < 0.0:
            raise ConfigError(dotted(name, i), f"a variance cannot be negative, got {x:g}")
        if strict and x == 0.0:
            raise ConfigError(dotted(name, i), "a measurement variance must be > 0 (R must be "
                              "positive definite)")
    return _ranged_list(vals, name)


def _yaw_kf(data: Mapping) -> YawKfCfg:
    w = "yaw_kf"
    t = require_table(data, w)
    reject_unknown(t, ("q", "r", "mode", "p0_diag"), w)
    return YawKfCfg(q=_variance(t, "q", w, strict=False), r=_variance(t, "r", w, strict=True),
                    mode=require_string(t, "mode", w, KF_MODES),
                    p0_diag=_variance_list(t, "p0_diag", w, 2, strict=False))  # type: ignore


def _tilt_kf(data: Mapping) -> TiltKfCfg:
    w = "tilt_kf"
    t = require_table(data, w)
    reject_unknown(t, ("q", "r_diag", "mode", "p0_diag", "accel_reject_m_s2", "accel_recovery_s"), w)
    return TiltKfCfg(q=_variance(t, "q", w, strict=False),
                     r_diag=_variance_list(t, "r_diag", w, 2, strict=True),  # type: ignore
                     mode=require_string(t, "mode", w, KF_MODES),
                     p0_diag=_variance_list(t, "p0_diag", w, 4, strict=False),  # type: ignore
                     accel_reject_m_s2=_ranged(t, "accel_reject_m_s2", w, minimum=0.0),
                     accel_recovery_s=_ranged(t, "accel_recovery_s", w, exclusive_minimum=0.0))


def _accel_kf(data: Mapping) -> AccelKfCfg:
    w = "accel_kf"
    t = require_table(data, w)
    reject_unknown(t, ("q", "r", "discriminator_m_s2", "zvu_buffer", "p0_diag"), w)
    return AccelKfCfg(
        q=_variance(t, "q", w, strict=False), r=_variance(t, "r", w, strict=True),
        discriminator_m_s2=_ranged(t, "discriminator_m_s2", w, minimum=0.0),
        zvu_buffer=_ranged_int(t, "zvu_buffer", w, minimum=1, maximum=ACCEL_ZVU_MAX),
        p0_diag=_variance_list(t, "p0_diag", w, 3, strict=False))  # type: ignore


def check_soft_iron(matrix: Any, name: str, *, rtol: float = 1e-6) -> np.ndarray:
    """Check a 3x3 soft-iron matrix (W or W^-1) is symmetric positive definite; returns it as
    an array. Raises ConfigError(name, ...) otherwise."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ConfigError(name, "must be a finite 3x3 matrix")
    scale = max(float(np.max(np.abs(m))), 1e-300)
    asym = float(np.max(np.abs(m - m.T)))
    if asym > rtol * scale:
        raise ConfigError(name, f"soft-iron matrix must be symmetric (max |M - M^T| = "
                          f"{asym:.3g})")
    eig = np.linalg.eigvalsh(0.5 * (m + m.T))
    if eig[0] <= 1e-9 * scale:
        raise ConfigError(name, f"soft-iron matrix must be positive definite (smallest "
                          f"eigenvalue {eig[0]:.3g})")
    return m


def _calibration(data: Mapping) -> CalibrationCfg:
    w = "calibration"
    t = require_table(data, w)
    reject_unknown(t, ("accel_offset_m_s2", "gyro_offset_rad_s", "mag_hard_iron",
                       "mag_soft_iron_inv", "mag_heading_offset_rad"), w)
    soft = require_matrix(t, "mag_soft_iron_inv", w, 3, 3)
    for i, row in enumerate(soft):
        for j, x in enumerate(row):
            check_range(x, f"calibration.mag_soft_iron_inv[{i}][{j}]",
                        "calibration.mag_soft_iron_inv[i][j]")
    check_soft_iron(soft, "calibration.mag_soft_iron_inv")

    def vec(key: str) -> Any:
        return _ranged_list(require_number_list(t, key, w, length=3), dotted(w, key))
    return CalibrationCfg(
        accel_offset_m_s2=vec("accel_offset_m_s2"),
        gyro_offset_rad_s=vec("gyro_offset_rad_s"),
        mag_hard_iron=vec("mag_hard_iron"),
        mag_soft_iron_inv=soft,
        mag_heading_offset_rad=_ranged(t, "mag_heading_offset_rad", w,
                                       minimum=-2.0 * math.pi, maximum=2.0 * math.pi))


def c_ident(name: str) -> str:
    """Config trajectory name -> C identifier part: "l-curves" -> "L_CURVES"."""
    return name.upper().replace("-", "_")


def _segment(seg: Any, name: str, v_m_s: float, limits: LimitsCfg) -> SegmentCfg:
    if not isinstance(seg, Mapping):
        raise ConfigError(name, f"a segment must be an inline table like {{ line_m = 1.0 }}, got "
                          f"{_type_name(seg)}")
    keys = set(seg)
    for k in keys:
        if k not in ("line_m", "arc_s", "w_rad_s", "turn_rad"):
            raise ConfigError(dotted(name, k), "unknown segment key (expected line_m, "
                              "arc_s + w_rad_s, or turn_rad)")
    seg_key = "trajectories.*.segments[i]."
    if keys == {"line_m"}:
        d = check_number(seg["line_m"], dotted(name, "line_m"), exclusive_minimum=0.0)
        check_range(d, dotted(name, "line_m"), seg_key + "line_m")
        if d / abs(v_m_s) > MAX_SEGMENT_S:
            raise ConfigError(dotted(name, "line_m"), f"{d:g} m at {abs(v_m_s):g} m/s takes "
                              f"{d / abs(v_m_s):.6g} s, more than {MAX_SEGMENT_S:g} s per segment")
        return SegmentCfg("line", d)
    if keys == {"arc_s", "w_rad_s"}:
        dur = check_number(seg["arc_s"], dotted(name, "arc_s"), exclusive_minimum=0.0)
        check_range(dur, dotted(name, "arc_s"), seg_key + "arc_s")
        w = check_number(seg["w_rad_s"], dotted(name, "w_rad_s"))
        if abs(w) > limits.w_max_rad_s:
            raise ConfigError(dotted(name, "w_rad_s"), f"|w| = {abs(w):g} rad/s exceeds "
                              f"limits.w_max_rad_s = {limits.w_max_rad_s:g}")
        check_range(w, dotted(name, "w_rad_s"), seg_key + "w_rad_s")
        return SegmentCfg("arc", dur, w)
    if keys == {"turn_rad"}:
        a = check_number(seg["turn_rad"], dotted(name, "turn_rad"))
        return SegmentCfg("turn", check_range(a, dotted(name, "turn_rad"), seg_key + "turn_rad"))
    if "arc_s" in keys and "w_rad_s" not in keys:
        raise ConfigError(dotted(name, "w_rad_s"), "missing key (an arc needs arc_s and w_rad_s)")
    if "w_rad_s" in keys and "arc_s" not in keys:
        raise ConfigError(dotted(name, "arc_s"), "missing key (an arc needs arc_s and w_rad_s)")
    raise ConfigError(name, f"a segment is exactly one of {{line_m}}, {{arc_s, w_rad_s}}, "
                      f"{{turn_rad}}; got keys {', '.join(sorted(keys)) or 'none'}")


def _check_command_bounds(w: str, start, segs, v_m_s: float, limits: LimitsCfg) -> None:
    """A builtin trajectory must pass the firmware's own LOAD_TRAJECTORY bounds: its start
    within limits.arena_half_m, its total duration at most limits.longest_run_s."""
    for i in (0, 1):
        if abs(start[i]) > limits.arena_half_m:
            raise ConfigError(dotted(dotted(w, "start"), i), f"{start[i]:g} m lies outside the "
                              f"arena |x|, |y| <= limits.arena_half_m = {limits.arena_half_m:g} m")
    total = sum(s.value / abs(v_m_s) if s.kind == "line" else s.value if s.kind == "arc" else 0.0
                for s in segs)
    if total > limits.longest_run_s:
        raise ConfigError(dotted(w, "segments"), f"the trajectory takes {total:.6g} s, more than "
                          f"limits.longest_run_s = {limits.longest_run_s:g} s")


def _trajectories(data: Mapping, limits: LimitsCfg) -> tuple[TrajectoryCfg, ...]:
    t = require_table(data, "trajectories")
    if not t:
        raise ConfigError("trajectories", "at least one trajectory is required")
    out: list[TrajectoryCfg] = []
    seen: dict[str, str] = {}
    for tname, body in t.items():
        w = dotted("trajectories", tname)
        if not _NAME_RE.match(tname):
            raise ConfigError(w, "a trajectory name must start with a letter and contain only "
                              "letters, digits, '-' and '_'")
        ident = c_ident(tname)
        if ident in seen:
            raise ConfigError(w, f"name clashes with trajectories.{seen[ident]} in C ({ident})")
        seen[ident] = tname
        if not isinstance(body, Mapping):
            raise ConfigError(w, f"must be a table, got {_type_name(body)}")
        reject_unknown(body, ("v_m_s", "start", "segments"), w)
        v = require_number(body, "v_m_s", w)
        if v == 0.0:
            raise ConfigError(dotted(w, "v_m_s"), "must be non-zero (lines are timed by "
                              "length / speed)")
        if abs(v) > limits.v_max_m_s:
            raise ConfigError(dotted(w, "v_m_s"), f"|v| = {abs(v):g} m/s exceeds "
                              f"limits.v_max_m_s = {limits.v_max_m_s:g}")
        check_range(v, dotted(w, "v_m_s"), "trajectories.*.v_m_s")
        start = require_number_list(body, "start", w, length=3)
        for i, x in enumerate(start):
            check_range(x, dotted(dotted(w, "start"), i), f"trajectories.*.start[{i}]")
        raw = require_list(body, "segments", w, min_length=1)
        if len(raw) > TRAJ_MAX_SEGMENTS:
            raise ConfigError(dotted(w, "segments"), f"at most {TRAJ_MAX_SEGMENTS} segments "
                              f"(TRAJ_MAX_SEGMENTS), got {len(raw)}")
        segs = tuple(_segment(s, dotted(dotted(w, "segments"), i), v, limits)
                     for i, s in enumerate(raw))
        if all(s.kind == "turn" for s in segs):
            raise ConfigError(dotted(w, "segments"), "needs at least one line_m or arc_s segment")
        _check_command_bounds(w, start, segs, v, limits)
        out.append(TrajectoryCfg(name=tname, ident=ident, v_m_s=v, start=start,  # type: ignore
                                 segments=segs))
    return tuple(out)


def _firmware(data: Mapping, trajectories: Sequence[TrajectoryCfg]) -> FirmwareCfg:
    w = "firmware"
    t = require_table(data, w)
    reject_unknown(t, ("default_trajectory", "default_controller", "default_feedback"), w)
    names = [tr.name for tr in trajectories]
    traj = require_string(t, "default_trajectory", w)
    if traj not in names:
        raise ConfigError("firmware.default_trajectory", f"{traj!r} is not a trajectory in "
                          f"[trajectories] ({', '.join(names)})")
    fb = require_string(t, "default_feedback", w)
    if fb not in DEFAULT_FEEDBACKS:
        extra = " ('truth' exists only in simulation)" if fb == "truth" else ""
        raise ConfigError("firmware.default_feedback", f"must be one of "
                          f"{', '.join(map(repr, DEFAULT_FEEDBACKS))}, got {fb!r}{extra}")
    return FirmwareCfg(default_trajectory=traj,
                       default_controller=require_string(t, "default_controller", w, CONTROLLERS),
                       default_feedback=fb)


OWNED_TABLES = ("robot", "rates", "limits", "lqr", "klancar", "yaw_kf", "tilt_kf", "accel_kf",
                "fusion", "calibration", "trajectories", "firmware", "control", "mpc")


#: Top-level tables only the host reads (simulation, the host side of the link): not part of the
#: design hash, so a new seed or a host timeout neither marks the headers stale nor changes the
#: firmware's boot hash.
HOST_ONLY_TABLES = ("sim", "link")


def known_sections() -> tuple[str, ...]:
    """The top-level tables a config may have: the ones this module validates and every one
    the packaged default config has (the host's, the board's, the link's ...: one source)."""
    try:
        packaged = tuple(read_tables(DEFAULT_CONFIG))
    except ConfigError:
        packaged = ()
    return tuple(dict.fromkeys(OWNED_TABLES + packaged))


def check_sections(data: Mapping) -> None:
    """A top-level table whose name is a near miss of a known section (``[lqrr]``) is a typo:
    ConfigError "unknown section [lqrr] (did you mean [lqr]?)". Other unknown tables belong to
    other parts of the toolchain and are kept (module docstring)."""
    import difflib

    known = known_sections()
    for name in data:
        if name in known or not isinstance(data[name], Mapping):
            continue
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.75)
        if close:
            raise ConfigError(name, f"unknown section [{name}] (did you mean [{close[0]}]?)")


def design_hash(data: Mapping) -> str:
    """sha256 (hex) of the canonical form of the tables the firmware is built from: every
    top-level table except :data:`HOST_ONLY_TABLES`, as compact JSON with sorted keys. Comments,
    key order, whitespace and number spelling (``1e3`` / ``1000.0``) do not change it; every
    value the firmware's headers come from does (an integer and a float are kept apart)."""
    def plain(v: Any) -> Any:
        if hasattr(v, "isoformat"):                 # TOML dates and times
            return {"toml-datetime": v.isoformat()}
        raise TypeError(f"cannot hash a {type(v).__name__}")

    tables = {k: v for k, v in data.items() if k not in HOST_ONLY_TABLES}
    blob = json.dumps(tables, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      default=plain)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


def parse_config(data: Mapping, *, source_name: str = "robot.toml", raw: bytes = b"") -> Config:
    """Validate a parsed TOML document (``raw``, the file bytes, is accepted for the callers that
    have them; the input hash is :func:`design_hash` of ``data``).

    Raises
    ------
    ConfigError
        naming the first offending dotted key.
    """
    check_sections(data)
    limits = _limits(data)
    trajectories = _trajectories(data, limits)
    return Config(
        robot=_robot(data), rates=_rates(data), limits=limits, lqr=_lqr(data),
        klancar=_klancar(data), yaw_kf=_yaw_kf(data), tilt_kf=_tilt_kf(data),
        accel_kf=_accel_kf(data), calibration=_calibration(data), trajectories=trajectories,
        firmware=_firmware(data, trajectories), control=_control(data), mpc=_mpc(data, limits),
        source_name=source_name,
        sha256=design_hash(data), tables=dict(data))


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a config file (default: codegen/robot.toml).

    Raises
    ------
    ConfigError
        unreadable file, TOML syntax error, or a key the design cannot use.
    """
    p = Path(path) if path is not None else DEFAULT_CONFIG
    data, raw = load_toml(p)
    return parse_config(data, source_name=p.name, raw=raw)


# --------------------------------------------------------------------------------------------
# the config reference: every key with unit, range, default and meaning (one source)
# --------------------------------------------------------------------------------------------

#: One line per key of robot.toml: ``"dotted.key": (unit, range, meaning)``. A key checked
#: against :data:`RANGES` gives ``None, None`` and takes its unit and range from there; the
#: default is read from the packaged robot.toml. Patterns: ``*`` a trajectory or disturbance-set
#: name, ``[i]`` an entry of a list of tables. ``python -m codegen --ranges`` prints the table,
#: docs/config.md is rendered from it (``python -m codegen --config-reference``), and
#: tests/test_config_reference.py fails for a key of robot.toml that has no line here, a line for
#: a key that no longer exists, or a stale docs/config.md. A new key: add its line here.
KEY_DOCS: dict[str, tuple[str | None, str | None, str]] = {
    # [robot]
    "robot.wheel_base_m": (None, None, "L, distance between the wheels (6.2.1)"),
    "robot.wheel_radius_m": (None, None, "r, wheel radius (6.2.1)"),
    "robot.encoder_ppr": (None, None, "pulses per revolution of each quadrature encoder"),
    "robot.encoder_quadrature": ("counts/pulse", "1 | 2 | 4", "x1, x2 or x4 decoding of the A/B edges"),
    "robot.gravity_m_s2": (None, None, "g used for the accelerometer calibration (4.3.1)"),
    # [rates]
    "rates.imu_dt_s": (None, None, "fusion loop period (6.2.3: 50 Hz)"),
    "rates.control_dt_s": (None, None, "control loop period; an integer multiple of imu_dt_s"),
    # [limits]
    "limits.v_max_m_s": (None, None, "controller saturation of the speed command (6.1.3)"),
    "limits.arena_half_m": (None, None, "commands' start and REINIT poses must have |x|, |y| within it (BAD_ARG otherwise)"),
    "limits.longest_run_s": (None, None, "the longest trajectory (sum of segment durations) or spin a command may ask for"),
    "limits.w_max_rad_s": (None, None, "controller saturation of the turn-rate command"),
    # [lqr]
    "lqr.q_diag": (None, None, "Q = diag(alpha_x, alpha_y, alpha_phi) of the LQR on the error model (3.5), Table 1"),
    "lqr.r_diag": (None, None, "R = diag of the input weights (speed, turn rate)"),
    "lqr.v_r_m_s": (None, None, "operating-point speed v_r of the linearisation"),
    "lqr.w_r_rad_s": (None, None, "operating-point turn rate w_r of the linearisation"),
    "lqr.discrete": ("", "true | false", "true: dlqr on the model discretised at control_dt_s; false: continuous LQR"),
    "lqr.schedule": ("", "true | false", "true: gains scheduled over (v_r, w_r), interpolated by the core; false: the fixed K"),
    "lqr.schedule_w": ("", "true | false", "true: design at each (v_r, w_r); false: the w_r = 0 design in every column"),
    "lqr.schedule_v_min_m_s": (None, None, "lowest v_r of the schedule grid (below it its gains are used)"),
    "lqr.schedule_v_points": ("points", "2 .. 16", "grid points over v_r"),
    "lqr.schedule_w_points": ("points", "2 .. 32", "grid points over w_r with schedule_w (sizes the core's table)"),
    "lqr.schedule_scale": ("", '"none" | "distance" | "lateral"', "weights above v_r_m_s: lateral scales alpha_y, alpha_phi by (v_r / v_r_m_s)^2, distance all of Q, none keeps Q"),
    "lqr.schedule_drive_lag_s": (None, None, "the schedule design's model of the wheel-speed lag (0: plain LQR)"),
    # [klancar]
    "klancar.zeta": (None, None, "damping ratio of the Klancar controller (3.13)-(3.20), Table 1"),
    "klancar.g": (None, None, "gain g of (3.16), Table 1"),
    # [yaw_kf]
    "yaw_kf.q": (None, None, "process noise of the gyro + magnetometer yaw filter, Q_k of (5.20)"),
    "yaw_kf.r": ("rad^2", None, "var(v^m), magnetometer yaw noise"),
    "yaw_kf.mode": ("", '"steady" | "recursive"', "steady-state gain (thesis firmware) or the recursive filter (5.1.1)"),
    "yaw_kf.p0_diag": (None, None, "initial covariance of the recursive yaw filter"),
    # [tilt_kf]
    "tilt_kf.q": (None, None, "process noise of the roll/pitch filter, Q_k of (5.22)"),
    "tilt_kf.r_diag": ("rad^2", None, "variance of the accelerometer pitch and roll"),
    "tilt_kf.mode": ("", '"steady" | "recursive"', "steady-state gain or the recursive filter"),
    "tilt_kf.p0_diag": (None, None, "initial covariance, states [theta, b_theta, psi, b_psi]"),
    "tilt_kf.accel_reject_m_s2": (None, None, "skip the accelerometer update while |a - g_body| exceeds this (0: never)"),
    "tilt_kf.accel_recovery_s": (None, None, "after this long of skips, accept near-g samples again"),
    # [fusion]
    "control.feedforward": ("", '"lag" | "thesis"', "feed forward the reference's (v_r, w_r) of t + motor.speed_lag_s + control_dt_s / 2 (lag) or of t (the thesis's 2.9/2.10)"),
    "mpc.horizon_steps": ("", "1 .. 40", "MPC stages of rates.control_dt_s (sizes the core's state: regenerate)"),
    "mpc.q_diag": ("1/m^2, 1/m^2, 1/rad^2", ">= 0", "MPC weights on e_x, e_y, e_phi (e_x = e_y: the squared distance to the reference, what the tracking RMS and the recovery bound score; e_phi: the weight at |e_phi| = pi/2, the core weighs e_phi by q_phi (1 - cos e_phi) at each stage's predicted heading error, which keeps the MPC from driving the path backwards and leaves the forward pose to the position weights; the terminal cost's DARE uses q_phi)"),
    "mpc.r_diag": ("s^2/m^2, s^2/rad^2", "> 0", "MPC weights on the command minus the reference, v and w"),
    "mpc.rho": ("", "> 0", "ADMM penalty (the optimum does not depend on it, the speed does)"),
    "mpc.max_iter": ("", "1 .. 255", "ADMM iterations per control step at most (bounds the M4 cost)"),
    "mpc.tol": ("m/s, rad/s", "> 0", "ADMM stops when the primal and dual residuals are below"),
    "mpc.terminal_v_min_m_s": ("m/s", "> 0", "the terminal cost P_N(v_r) is tabulated from here to limits.v_max_m_s"),
    "mpc.terminal_v_points": ("", "2 .. 16", "points of that table"),
    "health.stuck_s": ("s", "1..250 checks (gyro and accelerometer alternate)", "a sensor whose 3 axes stay within stuck_lsb of one sample this long -> IMU_STUCK (codegen refuses a window a healthy sensor would trip)"),
    "health.stuck_lsb": ("LSB", ">= 0", "how close to the first sample counts as unchanged"),
    "health.saturated_s": ("s", "1..250 checks", "an axis at full scale this long -> IMU_SATURATED"),
    "health.range_s": ("s", "1..250 samples", "out of the physical range this long -> IMU_RANGE"),
    "health.accel_norm_tol_g": ("g", "0 .. 1 (exclusive)", "| |a| - g | above this is out of range"),
    "health.mag_min_uT": ("uT", "< mag_max_uT", "calibrated |m| below this is out of range"),
    "health.mag_max_uT": ("uT", "mag_min_uT .. 1200", "calibrated |m| above this is out of range (a magnet)"),
    "health.enc_step_margin": ("", ">= 1", "an encoder step above this x the wheel's top speed over one control period -> ENC_STEP"),
    "health.stall_s": ("s", "1..250 control periods", "a wheel commanded faster than stall_min_rad_s with no count this long -> ENC_STALL"),
    "health.stall_min_rad_s": ("rad/s", ">= 0", "the wheel command above which a stall is judged"),
    "health.yaw_window_s": ("s", "control periods, bounded", "window over which the wheels' and the gyro's heading changes are compared"),
    "health.yaw_mismatch_rad": ("rad", ">= 0", "they differ by more -> WHEEL_YAW or GYRO_YAW (the magnetometer decides which)"),
    "health.whoami_period_s": ("s", ">= 0", "board: both sensors' WHO_AM_I re-read this often; a wrong one -> IMU_ID"),
    "fusion.estimator": ("", '"qkf" | "thesis"', "attitude estimator of the core: the quaternion filter or the thesis's 5.19/5.21"),
    "fusion.gyro_noise_density_rad_s_sqrt_hz": ("rad/s/sqrt(Hz)", ">= 0", "gyro white-noise density (FXAS21002C datasheet)"),
    "fusion.gyro_bias_walk_rad_s_sqrt_s": ("rad/s/sqrt(s)", ">= 0", "gyro bias instability as a random walk"),
    "fusion.gyro_scale_error": ("", ">= 0", "gyro scale-factor and misalignment error, 1 sigma, as a fraction of the rate"),
    "fusion.gyro_scale_turn_rad": ("rad", ">= 0", "the angle a turn lasts before it reverses or changes axis: the scale error adds up coherently over it"),
    "fusion.gyro_bias_init_rad_s": ("rad/s", ">= 0", "gyro bias left after calibration, 1 sigma"),
    "fusion.accel_noise_density_m_s2_sqrt_hz": ("m/s^2/sqrt(Hz)", ">= 0", "accelerometer noise density at rest (FXOS8700CQ datasheet)"),
    "fusion.motion_accel_density_m_s2_sqrt_hz": ("m/s^2/sqrt(Hz)", ">= 0", "non-gravity acceleration of the moving platform"),
    "fusion.accel_lowpass_s": ("s", ">= 0", "low-pass of the navigation-frame accelerometer"),
    "fusion.accel_gate_m_s2": ("m/s^2", ">= 0", "no inclination update while | |low-pass| - g | exceeds this ..."),
    "fusion.accel_recover_s": ("s", ">= 0", "... for longer than this (then it updates again)"),
    "fusion.mag_noise_density_uT_sqrt_hz": ("uT/sqrt(Hz)", ">= 0", "field noise, sensor plus local inhomogeneity"),
    "fusion.mag_horizontal_uT": ("uT", ">= 0", "horizontal geomagnetic field at the site"),
    "fusion.gyro_clip_fraction": ("", "0 .. 1", "a gyro axis at or above this x [board] gyro_range_dps is clipped: propagation unreliable (0: off)"),
    "fusion.gyro_clip_excess": ("x range", ">= 0", "1 sigma of a clipped sample's rate beyond the range (angle variance added per clipped sample)"),
    "fusion.mag_hard_iron_tau_s": ("s", ">= 0", "time constant of the hard-iron offset learnt while the field is rejected (0: off)"),
    "fusion.mag_hard_iron_turn_rad": ("rad", ">= 0", "the sensor must turn this far while the offset is learnt before it is adopted"),
    "fusion.reference_spread_tau_s": ("s", "> 0", "low-pass of each reference vector (navigation-frame specific force, horizontal field) and of its spread about that low-pass"),
    "fusion.accel_spread_weight": ("", ">= 0", "the specific force's measured spread grows the inclination's measurement variance by this x its per-axis mean square over g^2 (0: off)"),
    "fusion.mag_spread_corr_s": ("s", ">= 0", "the horizontal field's measured spread (the correlated part: the low-passed product of consecutive deviations) grows the heading's measurement variance as an error correlated over this time (0: off)"),
    "fusion.mag_lowpass_s": ("s", ">= 0", "low-pass of the field norm and dip the gate compares"),
    "fusion.mag_norm_tol": ("fraction", ">= 0", "field rejected when |m| differs from the reference by more than this"),
    "fusion.mag_dip_tol_rad": ("rad", "> 0", "... or its dip by more than this"),
    "fusion.mag_sample_tol": ("x tolerance", ">= 0", "... or the sample's own norm by more than this many tolerances"),
    "fusion.mag_ref_tau_s": ("s", "> 0", "reference low-pass while the field is accepted"),
    "fusion.mag_new_field_s": ("s", ">= 0", "a disturbed but steady field becomes the new reference after this"),
    "fusion.rest_gyro_rad_s": ("rad/s", ">= 0", "rest: gyro within this of its low-pass and of zero"),
    "fusion.rest_accel_m_s2": ("m/s^2", ">= 0", "rest: accelerometer within this of its low-pass"),
    "fusion.rest_lowpass_s": ("s", ">= 0", "low-pass of the rest detector"),
    "fusion.rest_time_s": ("s", ">= 0", "quiet this long = rest"),
    "fusion.bias_max_rad_s": ("rad/s", ">= 0", "clamp of the bias estimate per axis"),
    # [accel_kf]
    "accel_kf.q": (None, None, "process noise of the accelerometer double integration, Q_k of (5.24)"),
    "accel_kf.r": ("(m/s^2)^2", None, "accelerometer noise variance"),
    "accel_kf.discriminator_m_s2": (None, None, "|a| below this is treated as zero (6.1.2)"),
    "accel_kf.zvu_buffer": (None, None, "zero-velocity update after this many zero samples (6.1.2)"),
    "accel_kf.p0_diag": (None, None, "initial covariance of the recursive filter"),
    # [pose_ekf]
    "pose_ekf.accel_bias_walk_m_s2_sqrt_s": ("m/s^2/sqrt(s)", "0 .. 1", "body x/y accelerometer bias instability"),
    "pose_ekf.wheel_slip_std": ("fraction", "0 .. 0.5", "each rim's travel lost to slip per control step, 1 sigma"),
    "pose_ekf.gate_probability": ("probability", "0.5 < p < 1", "chi-square (3 dof) gate on the wheel innovation: a push/slip event"),
    "pose_ekf.suspect_probability": ("probability", "0.5 < p < 1", "between this and the gate the wheel update is held back"),
    "pose_ekf.quiet_probability": ("probability", "0 < p < 1", "an event is counted from the last update below this"),
    "pose_ekf.still_probability": ("probability", "0 < p < 1", "rest while the wheels are rejected: no force/turn and v ~ 0 at this level"),
    "pose_ekf.end_updates": ("updates", "1 .. 100", "passing updates in a row that close an event"),
    "pose_ekf.max_event_s": ("s", "0 < t <= 600", "an event longer than this is closed (the wheels trusted again)"),
    "pose_ekf.p0_diag": ("squared state units", "0 .. 1e4", "initial variances of v_x, v_y, phi, b, b_ax, b_ay"),
    # [calibration]
    "calibration.accel_offset_m_s2": (None, None, "a_c = a_m + offset (4.24); written by codegen calibrate-accel"),
    "calibration.gyro_offset_rad_s": (None, None, "w_c = w_m + offset (4.25); written by codegen calibrate-gyro"),
    "calibration.mag_hard_iron": (None, None, "V of B_c = W^-1 (B_m - V) (4.30); written by codegen calibrate-mag"),
    "calibration.mag_soft_iron_inv": (None, None, "W^-1, 3x3 symmetric positive definite (4.30)"),
    "calibration.mag_heading_offset_rad": (None, None, "magnetic north relative to the navigation X axis"),
    # [trajectories.NAME]
    "trajectories.*.v_m_s": (None, None, "reference speed of the trajectory (sign: direction)"),
    "trajectories.*.start": ("m, m, rad", "+-1e4 m, +-2 pi rad", "start pose [x, y, heading]"),
    "trajectories.*.segments[i].line_m": (None, None, "a straight line of this length at v_m_s"),
    "trajectories.*.segments[i].turn_rad": (None, None, "an instantaneous change of the reference heading"),
    "trajectories.*.segments[i].arc_s": (None, None, "an arc of this duration (with w_rad_s)"),
    "trajectories.*.segments[i].w_rad_s": (None, None, "the arc's constant turn rate"),
    # [firmware]
    "firmware.default_trajectory": ("", "a name in [trajectories]", "trajectory the firmware loads at boot"),
    "firmware.default_controller": ("", '"lqr" | "klancar"', "controller at boot"),
    "firmware.default_feedback": ("", '"odometry" | "gm" | "agm" | "ekf"', "pose the controller uses at boot ('truth' exists only in simulation)"),
    # [motor] (firmware/board/board_config.py)
    "motor.baud": ("baud", "1200 .. 921600", "Roboteq HDC2450 UART3 baud, 8N1"),
    "motor.right_channel": ("", "1 | 2", "Roboteq channel that drives the right wheel"),
    "motor.left_channel": ("", "1 | 2", "Roboteq channel that drives the left wheel"),
    "motor.right_sign": ("", "1 | -1", "flips a right motor mounted mirrored or wired reversed"),
    "motor.left_sign": ("", "1 | -1", "flips the left motor"),
    "motor.mode": ("", "0 | 1", "^MMOD sent at boot: 0 open loop, 1 closed-loop speed"),
    "motor.max_rpm": ("rpm", ">= 0.001", "^MXRPM configured in the driver (motor shaft): full scale of !G"),
    "motor.gear_ratio": ("motor rev/wheel rev", ">= 0.001", "motor revolutions per wheel revolution"),
    "motor.command": ("", '"G" | "M"', "G: one !G line per channel; M: one !M line for both"),
    "motor.watchdog_ms": ("ms", "10 .. 65000", "^RWD: the driver stops the motors when no command came for this long"),
    "motor.reply_timeout_ms": ("ms", "20 .. 65000", "no '+' from the driver for this long while commanding: motor fault"),
    "motor.echo_off": ("", "true | false", "send ^ECHOF 1 at boot (the driver echoes every character by default)"),
    "motor.status_poll_ms": ("ms", "20 .. 500", "ask the driver ?FF ?FS ~ECHOF ~MMOD ~RWD this often: flags set -> MOTOR_DRIVER; settings lost -> set-up sent again"),
    "motor.speed_lag_s": (None, None, "identified first-order lag of each wheel's speed behind its command (feedforward, MPC); sim.wheels.tau_s simulates it"),
    # [board] (firmware/board/board_config.py)
    "board.target": ("", '"frdm-k64f"', "the board the firmware is built for"),
    "board.imu_i2c": ("", "0 | 1", "I2C bus of the IMU (1: PTC10/PTC11, the AGM01 default)"),
    "board.i2c_hz": ("Hz", "100000 | 400000", "I2C bus clock"),
    "board.i2c_timeout_us": ("us", "100 .. 100000", "a byte that takes longer is a bus time-out"),
    "board.fxos8700_addr": ("", "0x1C .. 0x1F", "FXOS8700CQ I2C address (AGM01: 0x1E)"),
    "board.fxas21002_addr": ("", "0x20 | 0x21", "FXAS21002C I2C address"),
    "board.accel_range_g": ("g", "2 | 4 | 8", "accelerometer full scale"),
    "board.gyro_range_dps": ("deg/s", "250 | 500 | 1000 | 2000", "gyroscope full scale"),
    "board.imu_max_stale": ("ticks", "1 .. 50", "consecutive ticks without new sensor data before an IMU fault"),
    "board.encoder_right_sign": ("", "1 | -1", "sign applied to each extended right encoder count"),
    "board.encoder_left_sign": ("", "1 | -1", "sign applied to each extended left encoder count"),
    "board.hc06_baud": ("baud", "a standard HC-06 rate (9600 .. 1382400)", "UART4 baud to the HC-06 Bluetooth module"),
    "board.hc06_setup": ("", "true | false", "probe the module at hc06_baud, else at 9600 and reprogram it"),
    "board.hc06_name": ("", "string", "Bluetooth name the HC-06 is given"),
    "board.telemetry_decimation": ("ticks", "1 .. 250", "one telemetry frame every N ticks (5: 10 Hz)"),
    "board.link_timeout_ms": ("ms", "100 .. 60000", "link watchdog: no host frame this long while running is a LINK fault, motors zero"),
    "board.deadline_us": ("us", "1000 .. 1000000", "a tick whose processing takes longer is a missed deadline"),
    "board.mcu_watchdog_ms": ("ms", "30 .. 1000", "K64F WDOG time-out, refreshed after every completed tick: a hung loop resets the MCU"),
    "board.mcu_watchdog_boot_ms": ("ms", "1000 .. 60000", "WDOG time-out from reset until the 50 Hz loop starts"),
    # [sim] (host/sim/config.py; host only)
    "sim.seed": ("", "0 .. 2^63 - 1", "default noise seed (--seed overrides)"),
    "sim.substeps": ("", "1 .. 64", "closed-form arc sub-steps of the plant per IMU sample"),
    "sim.tail_s": ("s", "0 .. 600", "simulated time after the reference trajectory ends"),
    "sim.start_pose_error": ("m, m, rad", "-10 .. 10 each", "true start pose minus the trajectory start"),
    "sim.wheels.tau_s": ("s", "0 < tau <= 10", "first-order lag of each wheel speed behind its command"),
    "sim.wheels.slip": ("fraction", "0 .. 0.95 each", "right, left: rim speed lost to slip"),
    "sim.gyro.bias_rad_s": ("rad/s", "-1 .. 1 each", "constant residual gyro bias per axis"),
    "sim.gyro.bias_walk_rad_s_sqrt_s": ("rad/s/sqrt(s)", "0 .. 1", "gyro bias random walk"),
    "sim.gyro.noise_std_rad_s": ("rad/s", "0 .. 1", "gyro white noise per sample"),
    "sim.accel.bias_m_s2": ("m/s^2", "-5 .. 5 each", "residual accelerometer bias per axis"),
    "sim.accel.noise_std_m_s2": ("m/s^2", "0 .. 5", "accelerometer white noise per sample"),
    "sim.magnetometer.field_uT": ("uT", "> 0", "|B| of the Earth field (4.18)"),
    "sim.magnetometer.inclination_rad": ("rad", "-1.5 .. 1.5", "inclination delta: B_nav = |B| [cos d, 0, sin d], Z up"),
    "sim.magnetometer.yaw_noise_var_rad2": ("rad^2", "0 .. 1", "magnetometer noise as a yaw variance (matches yaw_kf.r)"),
    "sim.magnetometer.hard_iron_uT": ("uT", "3 numbers", "hard iron V of (4.26), added after the soft iron"),
    "sim.magnetometer.soft_iron": ("", "3x3 matrix", "soft iron W of (4.26)"),
    "sim.mount.roll_rad": ("rad", "-0.5 .. 0.5", "tilt of the IMU board against the level body (psi, 4.7)"),
    "sim.mount.pitch_rad": ("rad", "-0.5 .. 0.5", "tilt of the IMU board (theta)"),
    "sim.angular_disturbance.enabled": ("", "true | false", "the 0.5 rad turn of 6.1.1 on or off"),
    "sim.angular_disturbance.t_s": ("s", ">= 0", "when the robot is turned"),
    "sim.angular_disturbance.angle_rad": ("rad", "-pi .. pi", "how far it is turned"),
    "sim.angular_disturbance.duration_s": ("s", "0 < t <= 10", "how long the turn takes"),
    "sim.angular_disturbance.profile": ("", '"sine" | "box"', "rate profile of the turn"),
    "sim.kicks.enabled": ("", "true | false", "the kicks of 6.1.2 on or off"),
    "sim.kicks.duration_s": ("s", "0 < t <= 10", "duration of each kick"),
    "sim.kicks.profile": ("", '"sine" | "bang-bang"', "acceleration profile of a kick"),
    "sim.kicks.events[i].t_s": ("s", ">= 0", "when the kick starts"),
    "sim.kicks.events[i].dx_m": ("m", "-10 .. 10", "displacement along nav X"),
    "sim.kicks.events[i].dy_m": ("m", "-10 .. 10", "displacement along nav Y"),
    "sim.disturbance_sets.*.description": ("", "string", "what the set does (shown by simulate and report)"),
    "sim.disturbance_sets.*.assumption": ("", "string", "what the thesis does not give and the set assumes"),
    "sim.disturbance_sets.*.angular": ("", "true | false", "keep [sim.angular_disturbance] in this set"),
    "sim.disturbance_sets.*.kicks[i].t_s": ("s", ">= 0", "when the kick starts"),
    "sim.disturbance_sets.*.kicks[i].dx_m": ("m", "-10 .. 10", "displacement along nav X"),
    "sim.disturbance_sets.*.kicks[i].dy_m": ("m", "-10 .. 10", "displacement along nav Y"),
    "sim.disturbance_sets.*.kicks[i].duration_s": ("s", "0 < t <= 10", "duration of the kick"),
    "sim.disturbance_sets.*.kicks[i].profile": ("", '"sine" | "bang-bang" | "trapezoid" | "impulse"', "acceleration profile"),
    "sim.disturbance_sets.*.slips[i].t_s": ("s", ">= 0", "when the slip starts"),
    "sim.disturbance_sets.*.slips[i].duration_s": ("s", "> 0", "how long it lasts"),
    "sim.disturbance_sets.*.slips[i].right": ("fraction", "0 .. 1", "right wheel rim speed lost (1: spins without moving the ground)"),
    "sim.disturbance_sets.*.slips[i].left": ("fraction", "0 .. 1", "left wheel rim speed lost"),
    "sim.disturbance_sets.*.turns[i].t_s": ("s", ">= 0", "when the turn starts"),
    "sim.disturbance_sets.*.turns[i].angle_rad": ("rad", "-pi .. pi", "how far the robot is turned"),
    "sim.disturbance_sets.*.turns[i].duration_s": ("s", "0 < t <= 10", "how long the turn takes"),
    "sim.disturbance_sets.*.turns[i].profile": ("", '"sine" | "box"', "rate profile of the turn"),
    "sim.disturbance_sets.*.start_pose_error": ("m, m, rad", "-10 .. 10 each", "true start pose minus the trajectory start, for this set"),
    "sim.disturbance_sets.*.start_known": ("", "true | false", "the core is initialised at the true start pose"),
    "sim.metrics.kick_settle_s": ("s", "0 .. 60", "a detected kick is the accel displacement change until its end plus this"),
    "sim.metrics.divergence_m": ("m", "> 0", "position error beyond this (or NaN, or a fault) marks a run diverged"),
    "sim.slope.angle_deg": ("deg", "-30 .. 30", "inclination of the floor plane (0: level)"),
    "sim.slope.direction_deg": ("deg", "-360 .. 360", "nav direction the plane rises towards, counter-clockwise from nav X"),
    "sim.motor_field.right_uT_per_rad_s": ("uT/(rad/s)", "-100 .. 100 each", "body-frame field of the right motor current per rad/s of the wheel"),
    "sim.motor_field.left_uT_per_rad_s": ("uT/(rad/s)", "-100 .. 100 each", "body-frame field of the left motor current per rad/s of the wheel"),
    # [link] (codegen/protocol.py LINK_KEYS; host only)
    "link.baud": ("baud", "a standard rate", "host serial port baud (a USB-UART must match board.hc06_baud)"),
    "link.ack_timeout_s": ("s", "> 0", "wait this long for a command's ACK before resending it"),
    "link.retries": ("", ">= 0", "resends of an unanswered command (same seq)"),
    "link.hello_timeout_s": ("s", "> 0", "wait for HELLO after HELLO_REQ (protocol version check)"),
    "link.rx_timeout_s": ("s", "> 0", "no valid frame for this long: the device stopped answering"),
    "link.pil_boot_timeout_s": ("s", "> 0", "PIL: wait for the emulated firmware's first HELLO"),
    "link.pil_step_timeout_s": ("s", "> 0", "PIL: wait for the TELEMETRY that answers one SENSOR"),
    "link.heartbeat_s": ("s", "> 0, <= board.link_timeout_ms / 3", "keep-alive period of a tool that started motion"),
}


def config_keys(data: Mapping) -> dict[str, Any]:
    """Every leaf key of a parsed config as its KEY_DOCS pattern -> the first value seen
    (trajectory and disturbance-set names become ``*``, entries of a list of tables ``[i]``)."""
    out: dict[str, Any] = {}

    def walk(v: Any, path: str) -> None:
        if isinstance(v, Mapping):
            for k, x in v.items():
                walk(x, f"{path}.*" if path in ("trajectories", "sim.disturbance_sets")
                     else dotted(path, k))
        elif isinstance(v, list) and v and all(isinstance(i, Mapping) for i in v):
            for item in v:
                walk(item, path + "[i]")
        else:
            out.setdefault(path, v)
    walk(data, "")
    return out


def undocumented_keys(data: Mapping) -> list[str]:
    """Keys of a parsed config that have no line in KEY_DOCS (the test of the packaged
    config: none)."""
    return [k for k in config_keys(data) if k not in KEY_DOCS]


def _key_range(key: str) -> Range | None:
    for k in (key, key + "[i]", key + "[i][j]"):
        if k in RANGES:
            return RANGES[k]
    return None


def key_reference() -> list[dict[str, str]]:
    """Rows of the config reference: key, unit, range, default (from the packaged
    robot.toml) and meaning, in KEY_DOCS order."""
    defaults = config_keys(read_tables(DEFAULT_CONFIG))
    rows = []
    for key, (unit, rng, meaning) in KEY_DOCS.items():
        r = _key_range(key)
        if unit is None:
            unit = r.unit if r is not None else ""
        if rng is None:
            rng = (r.text().removesuffix(f" {r.unit}") if r.unit else r.text()) if r else ""
        d = defaults.get(key)
        if isinstance(d, bool):
            shown = "true" if d else "false"
        elif isinstance(d, str):
            shown = f'"{d}"'
        elif d is None:
            shown = "(optional)"
        else:
            shown = json.dumps(d)
        rows.append({"key": key, "unit": unit or "-", "range": rng or "-", "default": shown,
                     "meaning": meaning})
    return rows


def ranges_markdown() -> str:
    """The config reference as one Markdown table (``python -m codegen --ranges``): every key
    of the config with its unit, range, default and meaning."""
    lines = ["| key | unit | range | default | meaning |", "|---|---|---|---|---|"]
    for r in key_reference():
        cells = [f"`{r['key']}`", r["unit"], r["range"], f"`{r['default']}`", r["meaning"]]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def physical_ranges_markdown() -> str:
    """The RANGES table alone (codegen/README.md): the physical range every numeric key of the
    design is checked against, and why."""
    lines = ["| key | range | why |", "|---|---|---|"]
    for key, rng in RANGES.items():
        lines.append(f"| `{key}` | {rng.text()} | {rng.why} |")
    return "\n".join(lines) + "\n"


CONFIG_DOC_HEADER = """\
<!-- GENERATED FILE: do not edit. Rendered by `python -m codegen --config-reference` from
codegen/config.py (KEY_DOCS, RANGES) and the defaults of codegen/robot.toml; tests fail when it
is stale (tests/test_config_reference.py). -->

# The config reference (robot.toml)

Every key of `robot.toml` with its unit, the range it is checked against, its default (the
packaged config; `nwmr init DIR` copies it with its comments) and its meaning. `*` stands for a
trajectory or disturbance-set name, `[i]` for an entry of a list. `nwmr codegen --ranges` prints
the same table.

"""


def config_reference_markdown() -> str:
    """docs/config.md: a header saying it is generated, then the reference table."""
    return CONFIG_DOC_HEADER + ranges_markdown()
