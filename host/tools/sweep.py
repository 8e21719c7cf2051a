"""Design exploration: closed-loop runs over a grid or random sample of config keys times noise
seeds (`python -m host sweep`, host/cli/sweep.py).

A sweep is a list of settings (one value per swept dotted key, e.g. ``yaw_kf.q`` or
``lqr.q_diag[1]``) times a list of seeds. Each setting is the config with those keys changed,
validated by the same loaders as `simulate` (host.sim.config.load and host.core.params.load) before
any run. A run is host.sim.runner.simulate through the C core with the C plant (the path
`simulate` takes), so the default config with seed 1 gives exactly `simulate --seed 1`.

Results: one JSON shard per run under DIR/shards/, written atomically (temporary file +
os.replace) as soon as the run finishes; DIR/sweep.json holds the sweep's definition, so a
second call with the same arguments skips every run that has a shard (resume) and a different
sweep into the same folder is refused. At the end the shards are merged, in (setting, seed)
order, into DIR/runs.parquet. Everything in a row but wall_s and realtime_factor (timings) is a
function of the setting and seed only, so the table is the same for any number of workers,
locally or on a Dask cluster.
"""
from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.blas import single_thread
from host.console import Progress
from host.errors import UserError

SPEC_FILE = "sweep.json"
RUNS_FILE = "runs.parquet"
SHARD_DIR = "shards"
STATUSES = ("ok", "diverged", "failed")
TIMING_KEYS = ("wall_s", "realtime_factor")
# nested values of `simulate --json`, stored as JSON text in their column
NESTED_KEYS = ("kicks", "angular_disturbance", "yaw_rmse_by_source_rad")
SUMMARY_METRICS = ("rms_tracking_error_m", "max_tracking_error_m", "final_error_m",
                   "yaw_rmse_rad", "position_estimate_rmse_m", "control_effort_rad_s",
                   "rms_control_error_m")


# ------------------------------------------------------------------------------ keys and values
def _split_key(dotted: str) -> tuple[list[str], int | None]:
    """'lqr.q_diag[1]' -> (['lqr', 'q_diag'], 1); 'yaw_kf.q' -> (['yaw_kf', 'q'], None)."""
    idx = None
    key = dotted.strip()
    if key.endswith("]") and "[" in key:
        key, _, rest = key.partition("[")
        try:
            idx = int(rest[:-1])
        except ValueError:
            raise UserError(f"{dotted}: the index in [] must be a whole number") from None
        if idx < 0:
            raise UserError(f"{dotted}: the index in [] must be >= 0")
    parts = key.split(".")
    if len(parts) < 2 or not all(parts):
        raise UserError(f"{dotted}: expected a dotted config key such as yaw_kf.q or "
                        "lqr.q_diag[1]")
    return parts, idx


def _lookup(doc, dotted: str):
    """The current value at a dotted key of the TOML document (UserError if absent)."""
    parts, idx = _split_key(dotted)
    t = doc
    for i, p in enumerate(parts):
        if not hasattr(t, "keys") or p not in t:
            where = ".".join(parts[:i + 1])
            raise UserError(f"unknown config key {dotted!r}: {where} is not in the config")
        t = t[p]
    if idx is not None:
        if not isinstance(t, list):
            raise UserError(f"{dotted}: {'.'.join(parts)} is not a list")
        if idx >= len(t):
            raise UserError(f"{dotted}: index {idx} out of range ({'.'.join(parts)} has "
                            f"{len(t)} entries)")
        t = t[idx]
    return _plain(t)


def _plain(v):
    """tomlkit item -> plain Python value."""
    if hasattr(v, "unwrap"):
        return v.unwrap()
    return v


def _coerce(dotted: str, current, value):
    """value (parsed from the command line) converted to the type of the config's current
    value, or UserError."""
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise UserError(f"{dotted}: expected true or false, got {value!r}")
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not (isinstance(value, int) or (
                isinstance(value, float) and value.is_integer())):
            raise UserError(f"{dotted}: expected a whole number, got {value!r}")
        return int(value)
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"{dotted}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise UserError(f"{dotted}: expected a finite number, got {value!r}")
        return float(value)
    if isinstance(current, str):
        if not isinstance(value, str):
            raise UserError(f"{dotted}: expected a string, got {value!r}")
        return value
    if isinstance(current, list):
        if not isinstance(value, list) or len(value) != len(current):
            raise UserError(f"{dotted}: expected a list of {len(current)} values like "
                            f"{json.dumps(current)}, got {value!r}")
        return [_coerce(f"{dotted}[{i}]", c, v) for i, (c, v) in enumerate(zip(current, value))]
    raise UserError(f"{dotted}: a table cannot be swept; sweep one of its keys")


# ---------------------------------------------------------------------------------- the sweep
@dataclass
class Sweep:
    config_text: str
    config_name: str
    scenario: str
    controller: str
    feedback: str
    keys: list[str]
    settings: list[list]            # one value per key, per setting
    seeds: list[int]
    estimator: str | None = None    # the core's attitude estimator (None: the config's)

    def spec(self) -> dict:
        return {"config_sha256": hashlib.sha256(self.config_text.encode()).hexdigest(),
                "code": code_fingerprint(),
                "scenario": self.scenario, "controller": self.controller,
                "feedback": self.feedback, "keys": self.keys, "settings": self.settings,
                "seeds": self.seeds, "estimator": self.estimator}

    @property
    def n_runs(self) -> int:
        return len(self.settings) * len(self.seeds)


def code_fingerprint() -> str:
    """Hash of what decides a run's numbers: the C core and C plant sources (the cffi build's
    input hash) and the Python simulation (host/sim, host/core/params.py, codegen). A resumed sweep
    must have been started with the same code, or its old shards would mix in."""
    from host.core import build as corebuild

    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256(corebuild.source_hash().encode())
    for f in sorted([*(root / "host" / "sim").glob("*.py"), root / "host" / "core" / "params.py",
                     root / "host" / "core" / "app.py", root / "host" / "core" / "schedule.py",
                     *(root / "codegen").glob("*.py")]):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def setting_text(base_text: str, keys: list[str], values: list) -> str:
    """The config text with the swept keys set (comments and layout kept)."""
    return _setting_text(base_text, tuple(keys), json.dumps(values))


@functools.lru_cache(maxsize=256)
def _setting_text(base_text: str, keys: tuple, values_json: str) -> str:
    # cached: a sweep's validation, its workers and the report ask for the same setting's text
    # again and again
    import tomlkit

    values = json.loads(values_json)
    doc = _base_doc(base_text)
    saved = []                          # (container, key or index, the item it held)
    try:
        for dotted, v in zip(keys, values):
            parts, idx = _split_key(dotted)
            t = doc
            for p in parts[:-1]:
                t = t[p]
            where, at = (t, parts[-1]) if idx is None else (t[parts[-1]], idx)
            saved.append((where, at, where[at]))
            where[at] = v
        return tomlkit.dumps(doc)
    finally:
        # the shared document back as it was; should tomlkit not restore it to the very text,
        # the next setting parses afresh
        for where, at, item in reversed(saved):
            where[at] = item
        if saved and tomlkit.dumps(doc) != base_text:
            _base_doc.cache_clear()


@functools.lru_cache(maxsize=4)
def _base_doc(base_text: str):
    """The config text parsed with tomlkit (slow, and a report builds dozens of sweeps of the
    same text), shared by _setting_text, which sets a setting's values, renders the text and
    puts the items it replaced back."""
    import tomlkit

    try:
        return tomlkit.parse(base_text)
    except Exception as exc:            # tomlkit's errors have no common base class
        raise UserError(f"config: not valid TOML ({str(exc).splitlines()[0]})") from None


@dataclass
class SweepSpec:
    """What to sweep, as values (the flags of `python -m host sweep`, parsed from their text by
    host/cli/sweep.py; like SimulateOptions for `simulate`)."""
    scenario: str = "l-curves"          # a trajectory of the config
    controller: str = "lqr"             # host.core.enums.CONTROLLERS
    feedback: str = "agm"               # host.core.enums.FEEDBACKS
    # (dotted key, values): the settings are their cartesian product
    grid: Sequence[tuple[str, Sequence]] = ()
    # (dotted key, lo, hi): `samples` uniform draws of each (whole numbers for an int key)
    random: Sequence[tuple[str, float, float]] = ()
    samples: int | None = None
    sample_seed: int = 0                # seed of the random settings (not a noise seed)
    seeds: Sequence[int] = (1,)         # noise seeds, each run on every setting
    estimator: str | None = None        # the core's attitude estimator (None: the config's)
    config: str | Path | None = None    # None: codegen/robot.toml


def _check_seeds(seeds: Sequence[int]) -> list[int]:
    out = list(seeds)
    if not out:
        raise UserError("no seeds to run")
    for v in out:
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise UserError(f"seeds must be whole numbers >= 0, got {v!r}")
    if len(set(out)) != len(out):
        raise UserError("a seed is listed twice")
    return out


def build(spec: SweepSpec) -> Sweep:
    """The sweep of spec, every setting validated (UserError, one line)."""
    from codegen.tomlcompat import tomllib
    from host.sim import config
    from host.sim import runner

    scenario, controller, feedback = spec.scenario, spec.controller, spec.feedback
    runner.check_choice(controller, config.CONTROLLERS, "controller")
    runner.check_choice(feedback, config.FEEDBACKS, "feedback")
    overrides = runner.estimator_overrides(spec.estimator)       # unknown name: UserError
    path = Path(spec.config) if spec.config else config.DEFAULT_CONFIG
    try:
        text = path.read_text()
    except OSError as exc:
        raise UserError(f"cannot read config {path}: {exc.strerror}") from None
    try:
        doc = tomllib.loads(text)       # the values only (setting_text keeps the layout)
    except (tomllib.TOMLDecodeError, ValueError, RecursionError) as exc:
        raise UserError(f"config {path.name}: not valid TOML ({str(exc).splitlines()[0]})") from None
    seed_list = _check_seeds(spec.seeds)
    runner.check_choice(scenario, config.scenario_names(config.load(path)), "scenario")

    keys: list[str] = []
    axes: list[list] = []
    for k, vals in spec.grid:
        if k in keys:
            raise UserError(f"{k} is swept twice")
        cur = _lookup(doc, k)
        keys.append(k)
        axes.append([_coerce(k, cur, v) for v in vals])
    settings = [list(p) for p in itertools.product(*axes)] if axes else [[]]
    samples = spec.samples
    if spec.random:
        if not samples or samples < 1:
            raise UserError("--random needs --samples N (N >= 1)")
        rng = np.random.default_rng(spec.sample_seed)
        rkeys, draws = [], []
        for k, lo, hi in spec.random:
            if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
                raise UserError(f"--random {k}: needs finite lo <= hi, got {lo:g}:{hi:g}")
            if k in keys or k in rkeys:
                raise UserError(f"{k} is swept twice")
            cur = _lookup(doc, k)
            if isinstance(cur, bool) or not isinstance(cur, (int, float)):
                raise UserError(f"--random {k}: only numeric keys can be sampled")
            if isinstance(cur, int):
                a, b = int(math.ceil(lo)), int(math.floor(hi))
                if b < a:
                    raise UserError(f"--random {k}: no whole number between {lo:g} and {hi:g}")
                draws.append([int(x) for x in rng.integers(a, b + 1, samples)])
            else:
                draws.append([float(x) for x in rng.uniform(lo, hi, samples)])
            rkeys.append(k)
        sample_rows = [list(col) for col in zip(*draws)]
        settings = [s + r for s in settings for r in sample_rows]
        keys = keys + rkeys
    elif samples is not None:
        raise UserError("--samples needs at least one --random KEY=lo:hi")

    sw = Sweep(text, path.name, scenario, controller, feedback, keys, settings, seed_list,
               spec.estimator)
    # validate every setting with the loaders the runs use (one line, before any run)
    with tempfile.TemporaryDirectory() as td:
        for i, vals in enumerate(settings):
            p = Path(td) / path.name
            p.write_text(setting_text(text, keys, vals))
            where = ", ".join(f"{k} = {json.dumps(v)}" for k, v in zip(keys, vals))
            try:
                cfg = config.load(p)
                from host.sim import fast
                fast.design(cfg, scenario, controller, feedback, overrides)
                cfg.trajectory(scenario)
            except UserError as exc:
                raise UserError(f"{where}: {exc}" if where else str(exc)) from None
    return sw


# ------------------------------------------------------------------------------------ workers
_CFG_CACHE: dict[str, object] = {}
_TMP = None


def _config_for(text: str, name: str):
    """SimConfig for a config text, written once per process under a private folder."""
    global _TMP
    from host.sim import config

    digest = hashlib.sha256(text.encode()).hexdigest()
    cfg = _CFG_CACHE.get(digest)
    if cfg is None:
        if _TMP is None:
            _TMP = tempfile.mkdtemp(prefix="nwmr-sweep-")
        d = Path(_TMP) / digest[:16]
        d.mkdir(exist_ok=True)
        p = d / name
        p.write_text(text)
        cfg = _CFG_CACHE[digest] = config.load(p)
    return cfg


def control_effort_rad_s(res) -> float | None:
    """RMS over the control ticks and both wheels of the feedback part of the wheel command
    (command minus feedforward), rad/s: the effort axis of the thesis's Fig. 4."""
    rec = res.rec
    ctl = np.flatnonzero(rec["control_ran"] != 0)
    if not len(ctl):
        return None
    dv = rec["v_m_s"][ctl].astype(float) - rec["v_ff_m_s"][ctl]
    dw = rec["w_rad_s"][ctl].astype(float) - rec["w_ff_rad_s"][ctl]
    half = 0.5 * res.cfg.wheel_base_m
    r = res.cfg.wheel_radius_m
    wr = (dv + dw * half) / r
    wl = (dv - dw * half) / r
    v = math.sqrt(0.5 * (np.mean(wr * wr) + np.mean(wl * wl)))
    return v if math.isfinite(v) else None


def run_one(cfg, scenario: str, controller: str, feedback: str, seed: int,
            estimator: str | None = None) -> dict:
    """simulate + metrics of one run as a row dict (status ok/diverged/failed, never raises)."""
    from host.sim import metrics
    from host.sim import runner

    try:
        res = runner.simulate(cfg, scenario, controller, feedback, seed=seed, estimator=estimator)
        m = metrics.compute(res)
        m["estimator"] = runner.estimator_in_effect(cfg, estimator)     # as simulate --json names it
        m["control_effort_rad_s"] = None if m["diverged"] else control_effort_rad_s(res)
        m["status"] = "diverged" if m["diverged"] else "ok"
        m["error"] = None
    except Exception as exc:          # a failed run is a row, not a crash
        m = {"scenario": scenario, "controller": controller, "feedback": feedback,
             "engine": "core", "seed": seed, "status": "failed",
             "error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"}
    return m


def shard_name(setting: int, seed: int) -> str:
    return f"s{setting:06d}_seed{seed}.json"


def write_shard(shard_dir: Path, row: dict) -> None:
    """Atomically: a shard is either complete or absent, whenever the process dies."""
    final = Path(shard_dir) / shard_name(row["setting"], row["seed"])
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(row))
    os.replace(tmp, final)


_HEAP_KEPT: bool | None = None         # keep_heap's result, once per process


def keep_heap() -> bool:
    """Once per process that runs sweep chunks: glibc's malloc gives the heap top back to the
    kernel after a run frees its arrays and the next run touches fresh pages again, about 380
    page faults and 1.3-1.9 ms of system CPU per l-curves run (a quarter of its CPU; measured
    with getrusage). Trim and mmap thresholds of 64 MB keep those pages for the next run (0
    faults); the process keeps up to that much heap. No effect (False) off glibc."""
    global _HEAP_KEPT
    if _HEAP_KEPT is None:
        try:
            import ctypes

            libc = ctypes.CDLL(None)
            m_trim_threshold, m_mmap_threshold = -1, -3          # glibc malloc.h
            _HEAP_KEPT = bool(libc.mallopt(m_trim_threshold, 64 << 20)
                              and libc.mallopt(m_mmap_threshold, 64 << 20))
        except (OSError, AttributeError):
            _HEAP_KEPT = False
    return _HEAP_KEPT


def run_chunk(task: dict) -> list[dict]:
    """Runs of one setting for some seeds (the unit of work sent to a worker). With
    task["shard_dir"] (a folder the worker shares with the caller) each row is also written as
    its shard as soon as it is done."""
    keep_heap()
    single_thread()          # one BLAS thread in this worker process (host/blas.py)
    cfg = _config_for(task["config_text"], task["config_name"])
    rows = []
    for seed in task["seeds"]:
        m = run_one(cfg, task["scenario"], task["controller"], task["feedback"], seed,
                    task.get("estimator"))
        row = {"setting": task["setting"], **dict(zip(task["keys"], task["values"])), **m}
        row["seed"] = seed
        if task.get("shard_dir"):
            write_shard(Path(task["shard_dir"]), row)
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------- driver
def _tasks(sw: Sweep, todo: dict[int, list[int]], shard_dir: str | None, chunk: int):
    for s, seeds in todo.items():
        text = setting_text(sw.config_text, sw.keys, sw.settings[s])
        for i in range(0, len(seeds), chunk):
            yield {"config_text": text,
                   "config_name": sw.config_name, "scenario": sw.scenario,
                   "controller": sw.controller, "feedback": sw.feedback, "setting": s,
                   "keys": sw.keys, "values": sw.settings[s], "seeds": seeds[i:i + chunk],
                   "estimator": sw.estimator,
                   "shard_dir": shard_dir}


def prepare_out(sw: Sweep, out: Path) -> tuple[Path, dict[int, list[int]]]:
    """Creates DIR (or checks it holds this very sweep) and returns the shard folder and the
    runs still to do: {setting: [seeds]}."""
    out.mkdir(parents=True, exist_ok=True)
    spec_path = out / SPEC_FILE
    spec = sw.spec()
    if spec_path.exists():
        try:
            old = json.loads(spec_path.read_text())
        except (OSError, ValueError):
            raise UserError(f"--out {out}: {SPEC_FILE} is unreadable; use an empty folder") from None
        if old != json.loads(json.dumps(spec)):
            if {k: v for k, v in old.items() if k != "code"} == json.loads(json.dumps(
                    {k: v for k, v in spec.items() if k != "code"})):
                raise UserError(f"--out {out}: holds this sweep run with other code (the core "
                                "or the simulation changed since); use another folder or "
                                "delete it")
            raise UserError(f"--out {out}: holds a different sweep (see {spec_path}); "
                            "use another folder or delete it")
    else:
        tmp = spec_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(spec, indent=1))
        os.replace(tmp, spec_path)
    shards = out / SHARD_DIR
    shards.mkdir(exist_ok=True)
    have = {p.name for p in shards.glob("s*_seed*.json")}
    todo: dict[int, list[int]] = {}
    for s in range(len(sw.settings)):
        left = [seed for seed in sw.seeds if shard_name(s, seed) not in have]
        if left:
            todo[s] = left
    return shards, todo


def _stop_after() -> int | None:
    """NWMR_SWEEP_INTERRUPT_AFTER=N: behave as if Ctrl-C came after N finished runs (tests of
    the resume path; never set in normal use)."""
    v = os.environ.get("NWMR_SWEEP_INTERRUPT_AFTER")
    return int(v) if v else None


def execute(sw: Sweep, out: Path, workers: int | None = None, dask: str | None = None,
            chunk: int = 8, quiet: bool = False) -> Path:
    """Runs what is left of the sweep and writes DIR/runs.parquet. Returns its path."""
    shards, todo = prepare_out(sw, out)
    total = sw.n_runs
    left = sum(len(v) for v in todo.values())
    prog = Progress(total, "sweep", "runs", done=total - left, quiet=quiet)
    if not quiet:
        print(f"sweep: {len(sw.settings)} settings x {len(sw.seeds)} seeds = {total} runs, "
              f"{total - left} already done", file=sys.stderr, flush=True)
    stop = _stop_after()
    finished = 0

    def tick(k: int) -> None:
        nonlocal finished
        finished += k
        prog.advance(k)
        if stop is not None and finished >= stop:
            raise KeyboardInterrupt

    if dask:
        _run_dask(sw, todo, shards, dask, chunk, tick)
    else:
        n = workers or os.cpu_count() or 1
        # in this process one run at a time (progress and interruption per run)
        tasks = list(_tasks(sw, todo, str(shards), 1 if n == 1 else chunk))
        if n == 1 or len(tasks) <= 1:
            for t in tasks:
                tick(len(run_chunk(t)))
        else:
            _run_pool(tasks, n, tick)
    prog.finish()
    return merge(sw, out)


def _run_pool(tasks: list[dict], n: int, tick) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("fork") if sys.platform.startswith("linux") else None
    ex = ProcessPoolExecutor(max_workers=n, mp_context=ctx)
    try:
        pending = {ex.submit(run_chunk, t) for t in tasks}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                tick(len(f.result()))
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _run_dask(sw: Sweep, todo, shards: Path, address: str, chunk: int, tick) -> None:
    """On a Dask cluster: the workers return rows (they may not share this file system) and
    this process writes the shards as the results arrive."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UserError("--dask needs the 'distributed' package: pip install distributed") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    try:
        futs = client.map(run_chunk, list(_tasks(sw, todo, None, chunk)), pure=False)
        for _, rows in as_completed(futs, with_results=True):
            for row in rows:
                write_shard(shards, row)
            tick(len(rows))
    finally:
        client.close()


# ---------------------------------------------------------------------------------- the table
def _row_for_table(row: dict) -> dict:
    r = dict(row)
    for k in NESTED_KEYS:
        if k in r:
            r[k] = None if r[k] is None else json.dumps(r[k], sort_keys=True)
    return r


def columns(sw: Sweep) -> list[str]:
    from host.sim import metrics

    return (["setting", *sw.keys, "seed", "status", "error", "scenario", "controller",
             "feedback", "estimator", "engine", "duration_s", "n_samples", "diverged", "diverged_reason",
             "faults", *metrics.METRIC_KEYS, "control_effort_rad_s", *NESTED_KEYS, *TIMING_KEYS])


def load_rows(sw: Sweep, out: Path) -> list[dict]:
    shards = out / SHARD_DIR
    rows = []
    for s in range(len(sw.settings)):
        for seed in sw.seeds:
            p = shards / shard_name(s, seed)
            if not p.exists():
                raise UserError(f"{out}: run setting {s} seed {seed} has no result; run the "
                                "same sweep again to finish it")
            rows.append(json.loads(p.read_text()))
    return rows


def merge(sw: Sweep, out: Path) -> Path:
    """Shards -> DIR/runs.parquet (atomically), rows in (setting, seed) order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = load_rows(sw, out)
    cols = columns(sw)
    data = {c: [_row_for_table(r).get(c) for r in rows] for c in cols}
    types = {c: _arrow_type(c, data[c]) for c in cols}
    table = pa.table({c: pa.array(data[c], type=types[c]) for c in cols})
    meta = {"nwmr.sweep": json.dumps(sw.spec())}
    table = table.replace_schema_metadata(meta)
    final = out / RUNS_FILE
    tmp = out / f".{RUNS_FILE}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, final)
    return final


def _arrow_type(col: str, values: list):
    import pyarrow as pa

    if col in ("setting", "seed", "n_samples", "faults"):
        return pa.int64()
    if col == "diverged":
        return pa.bool_()
    if col in ("status", "error", "scenario", "controller", "feedback", "engine",
               "diverged_reason") or col in NESTED_KEYS:
        return pa.string()
    vals = [v for v in values if v is not None]
    if vals and all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return pa.int64()
    if vals and all(isinstance(v, str) for v in vals):
        return pa.string()
    if vals and all(isinstance(v, list) for v in vals):
        return pa.list_(pa.float64())
    return pa.float64()


def read_table(out: Path):
    import pyarrow.parquet as pq

    return pq.read_table(Path(out) / RUNS_FILE)
