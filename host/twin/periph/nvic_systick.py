"""NVIC, SysTick and the SCB registers the image touches, in the System Control Space
(ARMv7-M Architecture Reference Manual B3.2 "System Control Space", B3.3 SysTick, B3.4 NVIC;
K64 RM 3.2.2 "Nested Vectored Interrupt Controller": 86 IRQs, 4 priority bits (IPR[7:4])).

ISER 0xE000E100.., ICER 0xE000E180.., ISPR 0xE000E200.., ICPR 0xE000E280.., IPR 0xE000E400..
(byte per IRQ); SysTick CSR 0xE000E010, RVR 0x014, CVR 0x018; CPACR 0xE000ED88 (CP10/CP11 bits
23:20); SHPR2/3 0xE000ED1C/20. Level-sensitive peripheral requests: a request that is still
asserted when its handler returns pends again (B1.5.4). The image does not use SysTick; the
model counts it from the core clock if enabled.
"""
from __future__ import annotations

from .base import Periph

N_IRQ = 86


class Nvic(Periph):
    name = "NVIC/SCB"

    def __init__(self):
        super().__init__(0xE000E000)
        self.enabled = 0
        self.pending = 0
        self.level = 0           # asserted peripheral request lines
        self.active = set()
        self.prio = [0] * N_IRQ
        self.shpr = {}
        self.cpacr = 0
        self.systick = [0, 0, 0]
        self.systick_t0 = 0.0

    # called by the machine
    def exc_priority(self, exc: int) -> int:
        if exc < 16:
            return -1 if exc in (2, 3) else self.shpr.get(exc, 0) & 0xF0
        return self.prio[exc - 16] & 0xF0

    def any_pending_enabled(self) -> bool:
        return bool((self.pending | self.level) & self.enabled & ~self._active_mask())

    def _active_mask(self) -> int:
        m = 0
        for e in self.active:
            if e >= 16:
                m |= 1 << (e - 16)
        return m

    def pending_exception(self, cur_prio: int, primask: int):
        if primask:
            return None
        cand = (self.pending | self.level) & self.enabled & ~self._active_mask()
        best, bp = None, None
        irq = 0
        while cand:
            if cand & 1:
                p = self.prio[irq] & 0xF0
                if p < cur_prio and (bp is None or p < bp):
                    best, bp = irq, p
            cand >>= 1
            irq += 1
        return None if best is None else best + 16

    def activate(self, exc: int) -> None:
        self.active.add(exc)
        if exc >= 16:
            self.pending &= ~(1 << (exc - 16))

    def deactivate(self, exc: int) -> None:
        self.active.discard(exc)

    def set_level(self, irq: int, on: bool) -> None:
        if on:
            self.level |= 1 << irq
        else:
            self.level &= ~(1 << irq)
        if on and self.machine is not None and self.enabled >> irq & 1:
            self.machine.stop_at = 0

    # registers
    def read(self, off, size):
        if 0x100 <= off < 0x120:
            return self.enabled >> (32 * ((off - 0x100) // 4)) & 0xFFFFFFFF
        if 0x180 <= off < 0x1A0:
            return self.enabled >> (32 * ((off - 0x180) // 4)) & 0xFFFFFFFF
        if 0x200 <= off < 0x220:
            return (self.pending | self.level) >> (32 * ((off - 0x200) // 4)) & 0xFFFFFFFF
        if 0x400 <= off < 0x400 + N_IRQ:
            v = 0
            for i in range(size):
                if off - 0x400 + i < N_IRQ:
                    v |= self.prio[off - 0x400 + i] << (8 * i)
            return v
        if off == 0xD88:
            return self.cpacr
        if off == 0xD00:
            return 0x410FC241          # CPUID of a Cortex-M4 r0p1
        return 0

    def write(self, off, size, value):
        if 0x100 <= off < 0x120:
            self.enabled |= value << (32 * ((off - 0x100) // 4))
            self.machine.stop_at = 0
        elif 0x180 <= off < 0x1A0:
            self.enabled &= ~(value << (32 * ((off - 0x180) // 4)))
        elif 0x200 <= off < 0x220:
            self.pending |= value << (32 * ((off - 0x200) // 4))
            self.machine.stop_at = 0
        elif 0x280 <= off < 0x2A0:
            self.pending &= ~(value << (32 * ((off - 0x280) // 4)))
        elif 0x400 <= off < 0x400 + N_IRQ:
            for i in range(size):
                if off - 0x400 + i < N_IRQ:
                    self.prio[off - 0x400 + i] = (value >> (8 * i)) & 0xF0
        elif off == 0xD88:
            self.cpacr = value
        elif 0xD18 <= off < 0xD24:
            for i in range(size):
                self.shpr[4 + off - 0xD18 + i] = (value >> (8 * i)) & 0xF0

    def fpu_enabled(self) -> bool:
        return (self.cpacr >> 20) & 0xF == 0xF
