"""Where the image keeps what the twin reads back: offsets of fw_app_t's members (g_app in
board_k64f.c) from the ELF's DWARF debug information, so a change of the C structs never goes
out of step with the twin."""
from __future__ import annotations

import struct
from functools import lru_cache

import numpy as np


def struct_layout(elf_path: str, typedef: str) -> tuple[int, dict]:
    """(size, {member: offset}) of a typedef'd struct."""
    import os

    st = os.stat(elf_path)
    layouts = _layouts(elf_path, st.st_mtime_ns, st.st_size)
    if typedef not in layouts:
        raise KeyError(f"{typedef} not in the DWARF of {elf_path}")
    return layouts[typedef]


@lru_cache(maxsize=8)
def _layouts(elf_path: str, mtime_ns: int, size: int) -> dict:
    """Every typedef'd struct of the image, from one pass over its DWARF (a boot reads five;
    keyed by the file's mtime and size, so a rebuilt image is read again)."""
    from elftools.elf.elffile import ELFFile

    out: dict[str, tuple[int, dict]] = {}
    with open(elf_path, "rb") as fh:
        elf = ELFFile(fh)
        for cu in elf.get_dwarf_info().iter_CUs():
            for die in cu.iter_DIEs():
                name = die.attributes.get("DW_AT_name") if die.tag == "DW_TAG_typedef" else None
                if name is None or name.value.decode() in out:
                    continue
                st = die.get_DIE_from_attribute("DW_AT_type")
                if st.tag != "DW_TAG_structure_type" or "DW_AT_byte_size" not in st.attributes:
                    continue
                members = {ch.attributes["DW_AT_name"].value.decode():
                           ch.attributes["DW_AT_data_member_location"].value
                           for ch in st.iter_children() if ch.tag == "DW_TAG_member"}
                out[name.value.decode()] = (st.attributes["DW_AT_byte_size"].value, members)
    return out


class FwApp:
    """g_app (fw_app_t) of the running image."""

    def __init__(self, machine):
        self.m = machine
        self.base = machine.sym("g_app")
        p = machine.elf_path
        self.size, self.mem = struct_layout(p, "fw_app_t")
        _, self.stats = struct_layout(p, "fw_app_stats_t")
        self.out_size, self.out_mem = struct_layout(p, "app_output_t")
        _, self.app_mem = struct_layout(p, "app_t")
        _, self.timing_mem = struct_layout(p, "proto_timing_t")

    def u32(self, off: int) -> int:
        return self.m.read_u32(self.base + off)

    def stats_ticks(self) -> int:
        return self.u32(self.mem["stats"] + self.stats["ticks"])

    def stat(self, name: str) -> int:
        return self.u32(self.mem["stats"] + self.stats[name])

    def timing(self, name: str) -> int:
        return self.u32(self.mem["timing"] + self.timing_mem[name])

    def out_bytes(self) -> bytes:
        return self.m.read(self.base + self.mem["out"], self.out_size)

    def output(self, dtype: np.dtype):
        """g_app.out as one record of host.core.app.OUTPUT_DTYPE (same C layout: checked)."""
        if dtype.itemsize != self.out_size:
            raise RuntimeError(f"app_output_t is {self.out_size} bytes on the target, "
                               f"{dtype.itemsize} on the host")
        return np.frombuffer(self.out_bytes(), dtype=dtype)[0].copy()

    def imu(self) -> np.ndarray:
        """g_app.imu (imu_sample_t: gyro, accel, mag) as float32[9]."""
        return np.frombuffer(self.m.read(self.base + self.mem["imu"], 36), dtype="<f4").copy()

    def enc(self) -> tuple[int, int]:
        return struct.unpack("<ii", self.m.read(self.base + self.mem["enc"], 8))

    def app_state(self) -> int:
        _, app = self.mem["app"], self.app_mem
        return self.u32(self.mem["app"] + app["state"])

    def app_faults(self) -> int:
        return self.u32(self.mem["app"] + self.app_mem["faults"])
