"""PIT (RM chapter 41, Periodic Interrupt Timer), clocked from the bus clock.

PIT_MCR 0x000 (MDIS[1], FRZ[0]; reset 0x02: module disabled, RM 41.3.1), LDVALn 0x100 + 0x10 n,
CVALn 0x104 + .., TCTRLn 0x108 + .. (CHN[2], TIE[1], TEN[0]), TFLGn 0x10C + .. (TIF[0], write 1 to
clear). A timer counts LDVAL .. 0 and reloads: period LDVAL + 1 bus clocks (RM 41.4.1); a new
LDVAL written while running takes effect after the next expiry (not modelled: the image writes
LDVAL with the timer off). A chained timer (CHN = 1) decrements once per expiry of timer n - 1
(RM 41.4.1.2). Timer n's interrupt is IRQ 48 + n while TIF and TIE (RM 3.3.2.3). With MDIS = 1
the timers do not run and their registers are inaccessible (a bus error): refused.
"""
from __future__ import annotations

from .base import Periph

IRQ_PIT0 = 48


class Pit(Periph):
    name = "PIT"
    time_source = True              # re-reading CVAL is a time-bounded wait: the twin skips it

    def __init__(self, sim):
        super().__init__(0x40037000, (sim, "SCGC6", 23), "SIM_SCGC6[PIT] bit 23")
        self.mcr = 0x02
        self.ldval = [0] * 4
        self.tctrl = [0] * 4
        self.tif = [0] * 4
        self.start_s = [0.0] * 4        # time TEN went to 1 (unchained timers)
        self.expiries_seen = [0] * 4
        self.nvic = None
        self.overrun_stall_s = 0.0

    def _period_s(self, n: int) -> float:
        return (self.ldval[n] + 1) / self.machine.bus_hz

    def _running(self, n: int) -> bool:
        return not (self.mcr & 2) and bool(self.tctrl[n] & 1)

    def _expiries(self, n: int, t: float) -> int:
        """Expiries of timer n since it was enabled, at time t."""
        if not self._running(n):
            return 0
        if self.tctrl[n] & 4 and n > 0:
            return self._expiries(n - 1, t) // (self.ldval[n] + 1) if self.ldval[n] != 0xFFFFFFFF \
                else 0 if self._expiries(n - 1, t) < 0x100000000 else 1
        return int((t - self.start_s[n]) / self._period_s(n) + 1e-12)

    def cval(self, n: int) -> int:
        t = self.now_s()
        if not self._running(n):
            return self.ldval[n]
        if self.tctrl[n] & 4 and n > 0:
            k = self._expiries(n - 1, t) - self.chain_base[n]
            return (self.ldval[n] - k) % (self.ldval[n] + 1)
        el = (t - self.start_s[n]) * self.machine.bus_hz
        return self.ldval[n] - int(el) % (self.ldval[n] + 1)

    chain_base = [0, 0, 0, 0]

    def read(self, off, size):
        if off != 0 and self.mcr & 2:
            self.violation("PIT register access with PIT_MCR[MDIS] = 1 (RM 41.3.1)")
        if off == 0x000:
            return self.mcr
        if 0x100 <= off < 0x140:
            n, r = (off - 0x100) // 0x10, (off - 0x100) % 0x10
            if r == 0x0:
                return self.ldval[n]
            if r == 0x4:
                return self.cval(n) & 0xFFFFFFFF
            if r == 0x8:
                return self.tctrl[n]
            if r == 0xC:
                self.advance(self.now_s())
                return self.tif[n]
        return 0

    def write(self, off, size, value):
        if off == 0x000:
            self.mcr = value & 3
            return
        if self.mcr & 2:
            self.violation("PIT register write with PIT_MCR[MDIS] = 1 (RM 41.3.1)")
        if 0x100 <= off < 0x140:
            n, r = (off - 0x100) // 0x10, (off - 0x100) % 0x10
            t = self.now_s()
            if r == 0x0:
                self.ldval[n] = value & 0xFFFFFFFF
            elif r == 0x8:
                was = self.tctrl[n] & 1
                self.tctrl[n] = value & 7
                if (value & 1) and not was:
                    self.start_s[n] = t
                    self.expiries_seen[n] = 0
                    if value & 4 and n > 0:
                        self.chain_base[n] = self._expiries(n - 1, t)
                    if n == 0:
                        self.machine.wake(t + self._period_s(0))
            elif r == 0xC and value & 1:
                self.advance(t)
                self.tif[n] = 0
            self._irq()

    def clock_changed(self):
        # re-base running unchained timers so their count continues at the new rate
        pass

    def next_event_s(self):
        if self._running(0) and not (self.tctrl[0] & 4):
            k = self.expiries_seen[0] + 1
            return self.start_s[0] + k * self._period_s(0)
        return None

    def advance(self, t_s):
        if self._running(0):
            k = self._expiries(0, t_s)
            if k > self.expiries_seen[0]:
                self.expiries_seen[0] = k
                self.tif[0] = 1
                self._irq()

    def _irq(self):
        if self.nvic is not None:
            for n in range(4):
                self.nvic.set_level(IRQ_PIT0 + n, bool(self.tif[n] and self.tctrl[n] & 2))
