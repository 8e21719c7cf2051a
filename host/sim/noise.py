"""The unit normals of a run, ``np.random.default_rng(seed).standard_normal(shape)``, drawn in C.

host/sim/sensors.SensorSet draws a run's noise as four (n, 3) blocks of standard normals from
``np.random.default_rng(seed)``; the C plant needs the same numbers (a seed means the same
noise on both plants). NumPy spends about 67 instructions a normal (its bit generator is called
through a function pointer, 40,212 normals an l-curves run: 2.8 M instructions, the largest
part of a run's set-up). host/simc/sim_plant.c ``sim_standard_normal`` draws the same stream
inline: PCG64 from the generator's own state (NumPy seeds it, SeedSequence and all) and NumPy's
ziggurat with NumPy's own tables, read once per process from the symbol table of NumPy's
``numpy.random._generator`` extension (ELF; no copy of them lives in this project).

Same bits or NumPy: the first call of a process draws a check stream both ways (50,000
normals from a fixed seed, 9 of them from the tail; ~3 ms) and uses the C draw only when the
two are identical; without the tables (a stripped or non-ELF NumPy build), on any mismatch (a
NumPy release that changed its algorithm) or with ``NWMR_NUMPY_NORMALS=1`` it is NumPy's draw
itself. :func:`backend` says which (bench/bench_sweep.py prints it).
"""
from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

_TABLE_NAMES = ("ki_double", "wi_double", "fi_double")
_CHECK_SEED, _CHECK_COUNT = 20240513, 50_000

_STATE: dict = {}           # "ok": bool, "tab": the cffi sim_ziggurat_t, "why": str


def _elf_symbols(path: Path, names) -> dict[str, bytes]:
    """The bytes of the named data symbols of an ELF64 little-endian shared object (from its
    .symtab: local symbols included). {} for anything else or when a name is missing."""
    data = Path(path).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        return {}
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    secs = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    want, found = set(names), {}
    for sec in secs:
        if sec[1] != 2:                         # SHT_SYMTAB
            continue
        strtab = secs[sec[6]]
        for off in range(sec[4], sec[4] + sec[5], 24):
            st_name, _info, _other, shndx, value, size = struct.unpack_from("<IBBHQQ", data, off)
            end = data.index(b"\0", strtab[4] + st_name)
            name = data[strtab[4] + st_name:end].decode("ascii", "replace")
            if name in want and 0 < shndx < len(secs):
                s = secs[shndx]
                start = value - s[3] + s[4]
                found[name] = data[start:start + size]
    return found if set(found) == want else {}


def _load_tables():
    from host.core import ffi

    import numpy.random._generator as gen

    sym = _elf_symbols(Path(gen.__file__), _TABLE_NAMES)
    if not sym or any(len(v) != 256 * 8 for v in sym.values()):
        return None
    tab = ffi.new("sim_ziggurat_t *")
    ffi.memmove(tab.ki, sym["ki_double"], 256 * 8)
    ffi.memmove(tab.wi, sym["wi_double"], 256 * 8)
    ffi.memmove(tab.fi, sym["fi_double"], 256 * 8)
    return tab


def _draw_c(seed, count: int, tab) -> np.ndarray:
    from host.core import ffi, lib

    st = np.random.default_rng(seed).bit_generator.state["state"]
    g = ffi.new("sim_pcg64_t *")
    s, inc = int(st["state"]), int(st["inc"])
    g.state_hi, g.state_lo = s >> 64, s & 0xFFFFFFFFFFFFFFFF
    g.inc_hi, g.inc_lo = inc >> 64, inc & 0xFFFFFFFFFFFFFFFF
    out = np.empty(count)
    lib.sim_standard_normal(g, tab, ffi.cast("double *", ffi.from_buffer(out)), count)
    return out


def _setup() -> None:
    if _STATE:
        return
    _STATE.update(ok=False, tab=None)
    if os.environ.get("NWMR_NUMPY_NORMALS"):
        _STATE["why"] = "NWMR_NUMPY_NORMALS set"
        return
    try:
        tab = _load_tables()
    except (OSError, ValueError, struct.error, ImportError, AttributeError) as exc:
        _STATE["why"] = f"NumPy's ziggurat tables not readable ({type(exc).__name__})"
        return
    if tab is None:
        _STATE["why"] = "NumPy's ziggurat tables not found in its extension"
        return
    mine = _draw_c(_CHECK_SEED, _CHECK_COUNT, tab)
    ref = np.random.default_rng(_CHECK_SEED).standard_normal(_CHECK_COUNT)
    if not np.array_equal(mine.view(np.uint64), ref.view(np.uint64)):
        _STATE["why"] = "C stream differs from this NumPy's"
        return
    _STATE.update(ok=True, tab=tab, why="C (checked against NumPy)")


def standard_normal(seed, shape) -> np.ndarray:
    """``np.random.default_rng(seed).standard_normal(shape)``, the same bits, drawn in C when
    this process's check passed."""
    _setup()
    if not _STATE["ok"]:
        return np.random.default_rng(seed).standard_normal(shape)
    return _draw_c(seed, int(np.prod(shape)), _STATE["tab"]).reshape(shape)


def backend() -> str:
    """Which draw standard_normal uses in this process, and why."""
    _setup()
    return _STATE["why"] if _STATE["ok"] else f"NumPy ({_STATE['why']})"
