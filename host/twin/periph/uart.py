"""UART3 / UART4 (RM chapter 52, Universal Asynchronous Receiver/Transmitter), 8N1, no FIFO.

Registers (RM 52.3): BDH 0x0 (SBR[12:8] in [4:0]), BDL 0x1 (SBR[7:0]), C1 0x2, C2 0x3 (TIE[7],
TCIE[6], RIE[5], ILIE[4], TE[3], RE[2]), S1 0x4 (TDRE[7], TC[6], RDRF[5], IDLE[4], OR[3], NF[2],
FE[1], PF[0]; reset 0xC0), D 0x7, C4 0xA (BRFA[4:0]). Baud = UART module clock / (16 (SBR +
BRFA / 32)) (RM 52.4.3); UART2..5 run from the bus clock (RM 5.7 clock summary). RDRF and OR
clear by reading S1 then D (RM 52.3.5). The receive interrupt is RDRF with RIE, transmit TDRE with
TIE (RM 52.3.4); UART3 status IRQ 37, UART4 IRQ 66 (RM 3.3.2.3).

Line model: a byte takes 10 bit times at the sender's rate. When the two sides' rates differ by
more than 3 % (about half a bit over the 10-bit frame), the receiver samples the wrong bits: the
byte arrives garbled (a deterministic corruption) with FE set. The partner device (Roboteq, HC-06)
has its own rate. SBR = 0 disables the baud generator (no transfer).
"""
from __future__ import annotations

from .base import Periph

TOL = 0.03


def garble(b: int, ratio: float) -> int:
    """What a receiver sampling at the wrong rate reads: bits smeared across the frame."""
    bits = [(b >> i) & 1 for i in range(8)]
    out = 0
    for i in range(8):
        pos = (1.5 + i) * ratio - 0.5 - 1.0
        j = int(pos)
        out |= (bits[j] if 0 <= j < 8 else 1) << i
    return out if out != b else b ^ 0x55


class Uart(Periph):
    def __init__(self, name: str, base: int, gate, gate_text: str, irq: int):
        super().__init__(base, gate, gate_text)
        self.name = name
        self.irq = irq
        self.r = {0x0: 0, 0x1: 0x04, 0x2: 0, 0x3: 0, 0xA: 0}
        self.s1 = 0xC0
        self.rx_data = 0
        self.s1_read = 0
        self.tx_buf = None          # byte waiting in D
        self.tx_shift_end = None    # time the byte in the shift register is out
        self.tx_shift = None
        self.rx_queue = []          # (arrival time s, byte, sender baud)
        self.device = None
        self.nvic = None
        self.tx_log = []            # (time, byte as the device received it)
        self.framing_errors = 0
        self.overruns = 0

    # -- rates --------------------------------------------------------------------------------
    def sbr(self) -> int:
        return ((self.r[0x0] & 0x1F) << 8) | self.r[0x1]

    def baud(self) -> float:
        sbr = self.sbr()
        if sbr == 0:
            return 0.0
        return self.machine.bus_hz / (16.0 * (sbr + (self.r[0xA] & 0x1F) / 32.0))

    # -- registers ----------------------------------------------------------------------------
    def read(self, off, size):
        if off == 0x4:
            self.advance(self.now_s())
            self.s1_read = self.s1
            return self.s1
        if off == 0x7:
            v = self.rx_data
            if self.s1_read & 0x28:
                self.s1 &= ~0x2E            # RDRF, OR, NF, FE cleared by S1-then-D
                self.s1_read = 0
            self._irq()
            return v
        if off == 0x5:
            return 0
        return self.r.get(off, 0)

    def write(self, off, size, value):
        value &= 0xFF
        if off == 0x7:
            self.advance(self.now_s())
            if not (self.r[0x3] & 0x08):
                return
            self.tx_buf = value
            self.s1 &= ~0xC0
            self._start_tx(self.now_s())
        elif off in self.r:
            self.r[off] = value
        self._irq()

    # -- transfer -----------------------------------------------------------------------------
    def _start_tx(self, t: float) -> None:
        if self.tx_shift_end is None and self.tx_buf is not None:
            b = self.baud()
            if b <= 0:
                return
            self.tx_shift = (self.tx_buf, b)
            self.tx_buf = None
            self.tx_shift_end = t + 10.0 / b
            self.s1 |= 0x80                  # TDRE: D empty again, TC stays 0
            self.machine.wake(self.tx_shift_end)

    def inject(self, data: bytes, baud: float, t0: float | None = None) -> None:
        """The device sends data at its rate, starting at t0 (default: now, or after the
        bytes already queued)."""
        t = self.now_s() if t0 is None else t0
        if self.rx_queue:
            t = max(t, self.rx_queue[-1][0])
        for b in data:
            t += 10.0 / baud
            self.rx_queue.append((t, b, baud))
        if self.machine is not None and self.rx_queue:
            self.machine.wake(self.rx_queue[0][0])

    def next_event_s(self):
        ts = []
        if self.tx_shift_end is not None:
            ts.append(self.tx_shift_end)
        if self.rx_queue:
            ts.append(self.rx_queue[0][0])
        return min(ts) if ts else None

    def advance(self, t_s):
        while self.tx_shift_end is not None and self.tx_shift_end <= t_s:
            tend = self.tx_shift_end
            b, rate = self.tx_shift
            self.tx_shift_end = None
            self.tx_shift = None
            if self.device is not None:
                dev_baud = self.device.baud
                if abs(rate / dev_baud - 1.0) > TOL:
                    b = garble(b, dev_baud / rate)
                self.device.receive(b, tend)
            self.tx_log.append((tend, b))
            if self.tx_buf is not None:
                self._start_tx(tend)
            else:
                self.s1 |= 0x40              # TC
        while self.rx_queue and self.rx_queue[0][0] <= t_s:
            t, b, rate = self.rx_queue.pop(0)
            if not (self.r[0x3] & 0x04):
                continue
            mine = self.baud()
            fe = False
            if mine <= 0 or abs(rate / mine - 1.0) > TOL:
                b = garble(b, (mine or 1.0) / rate)
                fe = True
            if self.s1 & 0x20:
                self.s1 |= 0x08              # overrun: the new byte is lost
                self.overruns += 1
            else:
                self.rx_data = b
                self.s1 |= 0x20 | (0x02 if fe else 0)
                if fe:
                    self.framing_errors += 1
        self._irq()

    def _irq(self) -> None:
        c2 = self.r[0x3]
        on = bool((c2 & 0x80 and self.s1 & 0x80) or (c2 & 0x40 and self.s1 & 0x40) or
                  (c2 & 0x20 and self.s1 & 0x20))
        if self.nvic is not None:
            self.nvic.set_level(self.irq, on)
