"""FTM2 in quadrature decoder mode (RM chapter 40, FlexTimer Module).

Registers (RM 40.3): SC 0x00, CNT 0x04 (any write loads CNTIN, RM 40.3.3), MOD 0x08, CNTIN 0x4C,
MODE 0x54 (FTMEN[0], WPDIS[2]), FILTER 0x78 (CH0FVAL[3:0], CH1FVAL[7:4]), QDCTRL 0x80 (QUADEN[0],
QUADMODE[3]: 0 = phase A/B encoding, PHBFLTREN[6], PHAFLTREN[7]). In quadrature mode the counter
counts every edge of both phases (x4), up when phase A leads B, between CNTIN and MOD with wrap
(RM 40.4.25 "Quadrature Decoder mode"); the counter runs from the phase inputs, independent of
SC[CLKS]. The phases come in on FTM2_QD_PHA/PHB (PTB18/PTB19, ALT6, K64 data sheet pinout); the
model counts only when both pins are muxed to ALT6 and the inputs are pulled up (open-collector
encoders, README wiring table): a floating input counts nothing and is reported.
Not modelled: the input filter's delay (edges are far apart), TOF/overflow interrupts, the
count direction bit, FTM channels.
"""
from __future__ import annotations

from .base import Periph, sub_byte


class Ftm(Periph):
    def __init__(self, sim, port_b):
        super().__init__(0x4003A000, (sim, "SCGC6", 26), "SIM_SCGC6[FTM2] bit 26")
        self.name = "FTM2"
        self.r = {0x00: 0, 0x08: 0, 0x4C: 0, 0x54: 0x04, 0x78: 0, 0x80: 0}
        self.cnt = 0
        self.port_b = port_b
        self.floating_reported = False
        self.edges = 0

    def read(self, off, size):
        if off == 0x04:
            return self.cnt
        return self.r.get(off & ~3, 0) >> (8 * (off & 3))

    def write(self, off, size, value):
        if (off & ~3) == 0x04:
            self.cnt = self.r[0x4C] & 0xFFFF
            return
        o = off & ~3
        if o in self.r:
            self.r[o] = sub_byte(self.r[o], off, size, value)

    def inputs_ok(self) -> bool:
        pb = self.port_b
        if pb.mux(18) != 6 or pb.mux(19) != 6:
            return False
        return pb.pull_up(18) and pb.pull_up(19)

    def step(self, d: int) -> None:
        """The encoder moved d counts (x4 edges, + = A leads B)."""
        if not (self.r[0x80] & 1):
            return
        if not self.inputs_ok():
            if not self.floating_reported and self.port_b.mux(18) == 6:
                self.floating_reported = True
                self.machine.violations.append(
                    "FTM2: PTB18/PTB19 without pull-up (PCR PE/PS) with open-collector encoder "
                    "outputs: the inputs float, no counts")
            return
        lo, hi = self.r[0x4C] & 0xFFFF, self.r[0x08] & 0xFFFF
        span = hi - lo + 1
        self.cnt = lo + (self.cnt - lo + d) % span
        self.edges += abs(d)
