"""PORTA..PORTE pin control (RM chapter 11, Port Control and Interrupts).

PORTx_PCRn at 0x00 + 4 n (RM 11.5.1): PS[0] pull select (1 = up), PE[1] pull enable, SRE[2],
PFE[4], ODE[5] open drain, DSE[6], MUX[10:8], LK[15], IRQC[19:16] (0xB = interrupt on either
edge), ISF[24] write-1-to-clear. PORTx_ISFR at 0xA0 (RM 11.5.4), write 1 to clear. The reset
state of every pin modelled here is MUX = 0 (disabled / analog), except the debug pins.

Checks: every MUX written must match the wiring table of firmware/board/k64f/README.md (the
expected mux per pin is given to the model by the board); pins configured as inputs of open-
collector devices are reported floating when neither PE nor an external pull-up is present.
An interrupt-enabled pin sets ISF on the configured edge of its input level and the port's IRQ
stays pending while any ISF is set.
"""
from __future__ import annotations

from .base import Periph, sub_byte

PORT_IRQ = {0: 59, 1: 60, 2: 61, 3: 62, 4: 63}     # RM 3.3.2.3 interrupt vector assignments


class Port(Periph):
    def __init__(self, index: int, sim, wiring: dict):
        super().__init__(0x40049000 + 0x1000 * index, (sim, "SCGC5", 9 + index),
                         f"SIM_SCGC5[PORT{'ABCDE'[index]}] bit {9 + index}")
        self.index = index
        self.name = f"PORT{'ABCDE'[index]}"
        self.pcr = [0] * 32
        self.isfr = 0
        self.wiring = wiring         # pin -> ((allowed muxes), label)
        self.level = [1] * 32        # input level seen by the port (the board drives it)
        self.nvic = None

    def read(self, off, size):
        if off < 0x80:
            return self.pcr[off >> 2] >> (8 * (off & 3))
        if off == 0xA0:
            return self.isfr
        return 0

    def write(self, off, size, value):
        if off < 0x80:
            n = off >> 2
            old = self.pcr[n]
            v = sub_byte(old, off, size, value)
            if v & (1 << 24):
                self.isfr &= ~(1 << n)
            v &= ~(1 << 24)
            mux = (v >> 8) & 7
            if mux != ((old >> 8) & 7) and mux != 0:
                want = self.wiring.get(n)
                if want is None:
                    self.violation(f"P{'ABCDE'[self.index]}{n} set to ALT{mux}: the pin is not in "
                                   "the wiring table (firmware/board/k64f/README.md)")
                elif mux not in want[0]:
                    self.violation(f"P{'ABCDE'[self.index]}{n} set to ALT{mux}, the wiring table "
                                   f"says ALT{'/'.join(map(str, want[0]))} ({want[1]})")
            self.pcr[n] = v
        elif off == 0xA0:
            self.isfr &= ~value
        self._irq()

    def mux(self, n: int) -> int:
        return (self.pcr[n] >> 8) & 7

    def pull_up(self, n: int) -> bool:
        return (self.pcr[n] & 3) == 3

    def set_level(self, n: int, level: int) -> None:
        """The board drives pin n; sets ISF on the configured edge (IRQC, RM 11.5.1)."""
        old = self.level[n]
        self.level[n] = level
        irqc = (self.pcr[n] >> 16) & 0xF
        if old != level and self.mux(n) == 1:
            rising = level > old
            if irqc == 0xB or (irqc == 0x9 and rising) or (irqc == 0xA and not rising):
                self.isfr |= 1 << n
        self._irq()

    def _irq(self) -> None:
        if self.nvic is not None:
            self.nvic.set_level(PORT_IRQ[self.index], self.isfr != 0)
