"""Which firmware image an ELF file is, read from its symbol table (no pyelftools needed).

Every image the Makefile links keeps the STT_FILE symbols of its sources, and each board layer
has its own main file: ``mps2_pil.c`` (PIL: one TELEMETRY per SENSOR frame), ``mps2_sim.c``
(the robot in a box: streams telemetry over a simulated robot), ``mps2_replay.c`` (semihosting
replay), ``board_k64f.c`` (the FRDM-K64F image). ``check_image`` turns a wrong choice into one
line that says which image was expected and how to build it, before QEMU is started.
"""
from __future__ import annotations

import struct
from pathlib import Path

from ..errors import UserError

# kind -> (the board source that marks it, what it is, the file `make mps2` / `make` writes)
IMAGES = {
    "pil": ("mps2_pil.c", "the PIL image (one TELEMETRY per SENSOR frame)",
            "build/mps2/firmware-pil.elf"),
    "sim": ("mps2_sim.c", "the robot in a box (streams telemetry over a simulated robot)",
            "build/mps2/firmware-sim.elf"),
    "replay": ("mps2_replay.c", "the semihosting replay image", "build/mps2/firmware-replay.elf"),
    "k64f": ("board_k64f.c", "the FRDM-K64F robot image (does not run on QEMU mps2-an386)",
             "build/k64f/firmware.elf"),
}
EM_ARM = 40
SHT_SYMTAB = 2
STT_FILE = 4


def _file_symbols(data: bytes) -> set[str]:
    """Names of the STT_FILE symbols of a 32-bit little-endian ELF (empty when stripped)."""
    shoff = struct.unpack_from("<I", data, 0x20)[0]
    shentsize, shnum = struct.unpack_from("<HH", data, 0x2E)
    out: set[str] = set()
    for i in range(shnum):
        base = shoff + i * shentsize
        _name, sh_type, _fl, _addr, off, size, link, _info, _al, entsize = struct.unpack_from(
            "<10I", data, base)
        if sh_type != SHT_SYMTAB or entsize < 16:
            continue
        str_off, str_size = struct.unpack_from("<II", data, shoff + link * shentsize + 16)
        strtab = data[str_off:str_off + str_size]
        for k in range(size // entsize):
            st_name, _v, _s, st_info = struct.unpack_from("<IIIB", data, off + k * entsize)
            if st_info & 0xF == STT_FILE:
                end = strtab.find(b"\0", st_name)
                out.add(strtab[st_name:end].decode(errors="replace"))
    return out


def identify(path) -> str | None:
    """"pil" | "sim" | "replay" | "k64f" for a firmware image of this tree, None for any other
    ARM ELF (e.g. stripped); UserError when the file is missing or not a 32-bit ARM ELF."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read {p}: {exc.strerror or exc}") from None
    if data[:4] != b"\x7fELF":
        raise UserError(f"{p} is not an ELF file (the firmware images are build/mps2/*.elf)")
    if data[4] != 1 or data[5] != 1 or struct.unpack_from("<H", data, 0x12)[0] != EM_ARM:
        raise UserError(f"{p} is an ELF file but not a 32-bit ARM one (built for the host?): the "
                        "firmware images are build/mps2/*.elf (`make mps2`)")
    try:
        files = _file_symbols(data)
    except struct.error:
        return None
    for kind, (marker, _what, _where) in IMAGES.items():
        if marker in files:
            return kind
    return None


def check_image(path, expect: str, command: str) -> None:
    """UserError unless ``path`` is the ``expect`` image (an unknown ARM ELF passes: it may be
    a stripped build of the right one). ``command`` names the tool in the message."""
    kind = identify(path)
    if kind is None or kind == expect:
        return
    _m, want_what, want_where = IMAGES[expect]
    _m, got_what, _w = IMAGES[kind]
    hint = ""
    if kind == "sim" and expect == "pil":
        hint = "; the robot in a box is for monitor and calibrate (`--port sim`)"
    elif kind == "pil" and expect == "sim":
        hint = "; the PIL image is for `python -m host pil`"
    raise UserError(f"{path} is {got_what}, but {command} needs {want_what}: {want_where} "
                    f"(`make mps2` builds it){hint}")
