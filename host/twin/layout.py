"""Where the image keeps what the twin reads back: offsets of fw_app_t's members (g_app in
board_k64f.c) from the ELF's DWARF debug information, so a change of the C structs never goes
out of step with the twin."""
from __future__ import annotations

import struct
from functools import lru_cache

import numpy as np


@lru_cache(maxsize=4)
def struct_layout(elf_path: str, typedef: str) -> tuple[int, dict]:
    """(size, {member: (offset, type DIE name or None)}) of a typedef'd struct."""
    from elftools.elf.elffile import ELFFile

    with open(elf_path, "rb") as fh:
        elf = ELFFile(fh)
        dw = elf.get_dwarf_info()
        for cu in dw.iter_CUs():
            for die in cu.iter_DIEs():
                if die.tag == "DW_TAG_typedef" and die.attributes.get("DW_AT_name") and \
                        die.attributes["DW_AT_name"].value.decode() == typedef:
                    st = die.get_DIE_from_attribute("DW_AT_type")
                    if st.tag != "DW_TAG_structure_type":
                        continue
                    size = st.attributes["DW_AT_byte_size"].value
                    members = {}
                    for ch in st.iter_children():
                        if ch.tag == "DW_TAG_member":
                            nm = ch.attributes["DW_AT_name"].value.decode()
                            members[nm] = ch.attributes["DW_AT_data_member_location"].value
                    return size, members
    raise KeyError(f"{typedef} not in the DWARF of {elf_path}")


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
