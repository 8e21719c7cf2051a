"""SIM: clock gates and the system clock dividers (RM chapter 12, System Integration Module).

Checks: an access to a peripheral whose SIM_SCGCn gate is 0 is refused (RM 12.2.8-12.2.13: "when
the clock is disabled, any access to the peripheral's registers generates an error"), and the
OUTDIV1..4 fields of SIM_CLKDIV1 (RM 12.2.16) give clocks within the data-sheet limits
(K64P144M120SF5 data sheet, "Device clock specifications": core/system <= 120 MHz, bus <= 60
MHz, FlexBus <= 50 MHz, flash <= 25 MHz) with the core an integer multiple of the bus and flash
clocks (RM 5.5 "Clock divider values").
"""
from __future__ import annotations

from .base import Periph, sub_byte

# offsets from 0x40047000 (SIM_SOPT1); RM 12.2 memory map; reset values from the same table
REGS = {
    0x0000: ("SOPT1", 0x80000000), 0x1004: ("SOPT2", 0x00001000), 0x1028: ("SCGC1", 0x00000000),
    0x102C: ("SCGC2", 0x00000000), 0x1030: ("SCGC3", 0x00000000), 0x1034: ("SCGC4", 0xF0100030),
    0x1038: ("SCGC5", 0x00040182), 0x103C: ("SCGC6", 0x40000001), 0x1040: ("SCGC7", 0x00000006),
    0x1044: ("CLKDIV1", 0x00010000), 0x1048: ("CLKDIV2", 0x00000000),
}
LIMITS_HZ = {"core": 120e6, "bus": 60e6, "flexbus": 50e6, "flash": 25e6}


class Sim(Periph):
    name = "SIM"
    size = 0x2000

    def __init__(self):
        super().__init__(0x40047000)
        self.regs = {n: v for n, v in REGS.values()}
        self.mcg = None
        self.clocks = {}

    def read(self, off, size):
        r = REGS.get(off & ~3)
        if r is None:
            return 0
        return self.regs[r[0]] >> (8 * (off & 3))

    def write(self, off, size, value):
        r = REGS.get(off & ~3)
        if r is None:
            return
        name = r[0]
        self.regs[name] = sub_byte(self.regs[name], off, size, value)
        if name == "CLKDIV1":
            self.update_clocks()

    def dividers(self):
        v = self.regs["CLKDIV1"]
        return tuple(((v >> s) & 0xF) + 1 for s in (28, 24, 20, 16))

    def update_clocks(self) -> None:
        """MCGOUTCLK / OUTDIVn -> the machine's core and bus clock, checked against the limits."""
        mcgout = self.mcg.mcgout_hz() if self.mcg is not None else 20971520.0
        d1, d2, d3, d4 = self.dividers()
        c = {"core": mcgout / d1, "bus": mcgout / d2, "flexbus": mcgout / d3,
             "flash": mcgout / d4}
        self.clocks = c
        for k, lim in LIMITS_HZ.items():
            if c[k] > lim * (1 + 1e-9):
                self.violation(f"{k} clock {c[k] / 1e6:.2f} MHz above the {lim / 1e6:.0f} MHz "
                               f"limit (OUTDIV {d1}/{d2}/{d3}/{d4} of MCGOUTCLK "
                               f"{mcgout / 1e6:.2f} MHz; data sheet clock specifications)")
        if d2 % d1 or d4 % d1:
            self.violation(f"core/bus/flash dividers {d1}/{d2}/{d4}: the core clock must be an "
                           "integer multiple of the bus and flash clocks (RM 5.5)")
        if self.machine is not None:
            self.machine.set_core_hz(c["core"], c["bus"])
