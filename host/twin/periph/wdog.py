"""WDOG (RM chapter 23, Watchdog Timer): enabled out of reset (STCTRLH reset 0x01D3, WDOGEN = 1),
refresh/unlock words at WDOG_UNLOCK (0x0E). Checks: the two unlock words 0xC520, 0xD928 with the
second within 20 bus clocks of the first (RM 23.3.1 "Unlocking and updating the watchdog"), the
first unlock word within the WCT of 256 bus clocks after reset and the register update within
256 bus clocks after the unlock (RM 23.3.2 "The watchdog configuration time (WCT)"), and no
write to a protected register outside such a window (the chip resets). A watchdog left enabled resets the part after TOVAL (reset 0x004C4B4C) LPO (1 kHz)
cycles.
"""
from __future__ import annotations

from .base import Periph

UNLOCK_1, UNLOCK_2 = 0xC520, 0xD928


class Wdog(Periph):
    name = "WDOG"

    def __init__(self):
        super().__init__(0x40052000)
        self.stctrlh = 0x01D3
        self.unlock_first_cycle = None     # core cycle of the first unlock word
        self.window_end = None             # core cycle where the update window closes
        self.writes_done = []

    @property
    def enabled(self) -> bool:
        return bool(self.stctrlh & 1)

    def _bus_clocks(self, cycles: int) -> float:
        m = self.machine
        return cycles * m.bus_hz / m.core_hz

    def read(self, off, size):
        if off == 0x00:
            return self.stctrlh
        return 0

    def write(self, off, size, value):
        now = self.machine.now()
        if off == 0x0E and size == 2:
            if value == UNLOCK_1:
                if self.window_end is None and self._bus_clocks(now) > 256:
                    self.violation(f"first unlock word {self._bus_clocks(now):.0f} bus clocks "
                                   "after reset (> WCT 256): the chip resets (RM 23.3.2)")
                self.unlock_first_cycle = now
                return
            if value == UNLOCK_2 and self.unlock_first_cycle is not None:
                gap = self._bus_clocks(now - self.unlock_first_cycle)
                if gap > 20:
                    self.violation(f"second unlock word {gap:.0f} bus clocks after the first "
                                   "(> 20): the chip resets (RM 23.3.1)")
                self.window_end = now + int(256 * self.machine.core_hz / self.machine.bus_hz)
                self.unlock_first_cycle = None
                return
            self.violation(f"unexpected word 0x{value:04X} at WDOG_UNLOCK: the chip resets")
            return
        if self.window_end is None or now > self.window_end:
            self.violation(f"write to WDOG offset 0x{off:02X} outside the unlock window "
                           "(256 bus clocks after the unlock, RM 23.3.2): the chip resets")
            return
        if off == 0x00:
            self.stctrlh = value & 0xFFFF
        self.writes_done.append((off, value))

    def next_event_s(self):
        if self.enabled:
            return 0x004C4B4C / 1000.0
        return None

    def advance(self, t_s):
        if self.enabled and t_s >= 0x004C4B4C / 1000.0:
            self.violation("watchdog time-out: the chip resets")
