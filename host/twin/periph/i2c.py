"""I2C0 / I2C1 master (RM chapter 51, Inter-Integrated Circuit).

Registers (RM 51.3): A1 0x0, F 0x1 (MULT[7:6], ICR[5:0]), C1 0x2 (IICEN[7], IICIE[6], MST[5],
TX[4], TXAK[3], RSTA[2]), S 0x3 (TCF[7], IAAS[6], BUSY[5], ARBL[4], RAM[3], SRW[2], IICIF[1],
RXAK[0]; reset 0x80; ARBL and IICIF write 1 to clear), D 0x4, C2 0x5, FLT 0x6.
SCL = bus clock / (mul x SCL divider(ICR)) (RM 51.4.1.10, "I2C divider and hold values" table).

State machine (RM 51.4.1 "I2C protocol", 51.5 "Initialization/application information"):
- C1[MST] 0 -> 1 generates a START and sets BUSY; with SDA held low by a device (or the bus
  busy) the START cannot be generated: ARBL and IICIF set, MST cleared.
- In master transmit (TX = 1), writing D sends 8 bits + the ACK clock (9 SCL periods); then TCF
  and IICIF set and RXAK holds the slave's acknowledge (1 = NACK).
- RSTA = 1 generates a repeated START. The twin's rule: D written less than RSTA_SETTLE_CYCLES
  core clocks after RSTA is lost (the controller is still producing the repeated START); NXP's
  SDK driver waits six NOP-loop iterations there (fsl_i2c.c, I2C_MasterRepeatedStart). This
  number is the twin's, not the RM's.
- In master receive (TX = 0), reading D returns the last byte and starts the next reception
  (the first read after the address is the dummy read). The ACK sent after a received byte is
  TXAK (0 = ACK). A STOP (MST 1 -> 0) after a byte that was ACKed leaves the slave driving the
  next bit: when that bit is 0 the STOP fails and SDA stays low (a stuck bus).
- MST 1 -> 0 generates a STOP; BUSY clears.
The devices are objects with address, ack(addr_rw), write(byte), read(), start(), stop().
"""
from __future__ import annotations

from .base import Periph

# SCL divider for ICR 0x00..0x3F (RM 51.4.1.10 table)
SCL_DIV = (20, 22, 24, 26, 28, 30, 34, 40, 28, 32, 36, 40, 44, 48, 56, 68,
           48, 56, 64, 72, 80, 88, 104, 128, 80, 96, 112, 128, 144, 160, 192, 240,
           160, 192, 224, 256, 288, 320, 384, 480, 320, 384, 448, 512, 576, 640, 768, 960,
           640, 768, 896, 1024, 1152, 1280, 1536, 1920, 1280, 1536, 1792, 2048, 2304, 2560,
           3072, 3840)
RSTA_SETTLE_CYCLES = 24
FAST_MODE_MAX_HZ = 400e3


class Bus:
    """The two wires and the devices on them."""

    def __init__(self):
        self.devices = []
        self.sda_stuck = False       # a device holds SDA low (reset mid-read, power glitch)
        self.selected = None
        self.scl_clocks_gpio = 0

    def find(self, addr7: int):
        for d in self.devices:
            if d.addr7 == addr7 and d.present():
                return d
        return None


class I2c(Periph):
    def __init__(self, name: str, base: int, gate, gate_text: str, bus: Bus):
        super().__init__(base, gate, gate_text)
        self.name = name
        self.bus = bus
        self.f = 0
        self.c1 = 0
        self.s = 0x80
        self.d_rx = 0xFF
        self.busy_until = None       # time the current byte completes
        self.pending = None          # ("tx", byte) or ("rx",)
        self.rsta_cycle = None
        self.after_rsta = False
        self.addressed = None        # device, read?
        self.phase = "idle"          # idle, addr, tx, rx
        self.last_acked = False
        self.log = []                # (time, event, detail)
        self.transfers = 0
        self.bytes_done = 0

    def scl_hz(self) -> float:
        mul = (1, 2, 4, 4)[self.f >> 6]
        return self.machine.bus_hz / (mul * SCL_DIV[self.f & 0x3F])

    def read(self, off, size):
        if off == 0x1:
            return self.f
        if off == 0x2:
            return self.c1 & ~0x04
        if off == 0x3:
            self.advance(self.now_s())
            return self.s
        if off == 0x4:
            self.advance(self.now_s())
            v = self.d_rx
            if self.c1 & 0x20 and not (self.c1 & 0x10) and self.busy_until is None:
                self._begin(("rx",))
            return v
        return 0

    def write(self, off, size, value):
        value &= 0xFF
        t = self.now_s()
        self.advance(t)
        if off == 0x1:
            self.f = value
            if self.scl_hz() > FAST_MODE_MAX_HZ * 1.0001 and self.c1 & 0x80:
                self.violation(f"SCL {self.scl_hz() / 1e3:.0f} kHz above fast mode 400 kHz")
        elif off == 0x2:
            old = self.c1
            self.c1 = value & ~0x04
            if not (value & 0x80):
                self._abort()
                return
            if value & 0x20 and not (old & 0x20):
                if self.scl_hz() > FAST_MODE_MAX_HZ * 1.0001:
                    self.violation(f"SCL {self.scl_hz() / 1e3:.0f} kHz above fast mode 400 kHz")
                if self.bus.sda_stuck or (self.s & 0x20):
                    self.s |= 0x12          # ARBL | IICIF
                    self.c1 &= ~0x20
                    self.log.append((t, "arbl", "START with SDA low"))
                    self._irq()
                    return
                self.s |= 0x20              # BUSY
                self.phase = "addr"
                self.transfers += 1
                self.log.append((t, "start", None))
                for d in self.bus.devices:
                    d.start()
            elif (old & 0x20) and not (value & 0x20):
                self._stop(t)
            elif value & 0x04 and old & 0x20:
                self.rsta_cycle = self.machine.now()
                self.phase = "addr"
                self.log.append((t, "rstart", None))
                for d in self.bus.devices:
                    d.start()
        elif off == 0x3:
            self.s &= ~(value & 0x12)
        elif off == 0x4:
            if not (self.c1 & 0x20) or not (self.c1 & 0x10):
                return
            if self.rsta_cycle is not None and \
                    self.machine.now() - self.rsta_cycle < RSTA_SETTLE_CYCLES:
                self.log.append((t, "lost", value))
                self.machine.violations.append(
                    f"{self.name}: D written {self.machine.now() - self.rsta_cycle} core clocks "
                    f"after RSTA (< {RSTA_SETTLE_CYCLES}): the address byte is lost")
                self.rsta_cycle = None
                return
            self.rsta_cycle = None
            self._begin(("tx", value))

    def _begin(self, what) -> None:
        self.s &= ~0x80                     # TCF = 0 while transferring
        self.pending = what
        self.busy_until = self.now_s() + 9.0 / self.scl_hz()
        self.machine.wake(self.busy_until)

    def _abort(self) -> None:
        self.pending = None
        self.busy_until = None
        self.phase = "idle"
        self.s &= ~0x20
        self.s |= 0x80

    def _stop(self, t: float) -> None:
        self.pending = None
        self.busy_until = None
        if self.phase == "rx" and self.last_acked and self.addressed is not None:
            nxt = self.addressed[0].peek()
            if not (nxt & 0x80):
                self.bus.sda_stuck = True
                self.machine.violations.append(
                    f"{self.name}: STOP after an ACKed last byte: the slave drives SDA low "
                    "(TXAK must be set before the last byte)")
        if not self.bus.sda_stuck:
            self.s &= ~0x20
        for d in self.bus.devices:
            d.stop()
        self.phase = "idle"
        self.addressed = None
        self.log.append((t, "stop", None))

    def next_event_s(self):
        return self.busy_until

    def advance(self, t_s):
        if self.busy_until is None or self.busy_until > t_s:
            return
        self.busy_until = None
        what, self.pending = self.pending, None
        self.bytes_done += 1
        if what[0] == "tx":
            b = what[1]
            if self.phase == "addr":
                dev = self.bus.find(b >> 1)
                ack = dev is not None and dev.ack(b)
                self.addressed = (dev, bool(b & 1)) if ack else None
                self.s = (self.s & ~0x01) | (0 if ack else 1)
                self.phase = "rx" if (ack and b & 1) else "tx"
                self.log.append((t_s, "addr", b))
            else:
                ack = self.addressed is not None and self.addressed[0].write(b)
                self.s = (self.s & ~0x01) | (0 if ack else 1)
                self.log.append((t_s, "tx", b))
        else:
            dev = self.addressed[0] if self.addressed else None
            self.d_rx = dev.read() if dev is not None else 0xFF
            self.last_acked = not (self.c1 & 0x08)
            self.log.append((t_s, "rx", self.d_rx))
        self.s |= 0x80 | 0x02               # TCF | IICIF
        self._irq()

    def _irq(self) -> None:
        pass                                 # the image polls IICIF (IICIE = 0)
