"""A register-file I2C slave: the first byte written after the address is the register pointer,
later writes store and auto-increment, reads return from the pointer and auto-increment (the
datasheets' "auto-increment" / burst read behaviour; devices override next_addr)."""
from __future__ import annotations


class RegSlave:
    name = "slave"

    def __init__(self, addr7: int):
        self.addr7 = addr7
        self.regs = bytearray(256)
        self.ptr = 0
        self.first = True
        self.fault_nack = False          # does not acknowledge its address
        self.dead_after_s = None         # stops answering from this time on
        self.who_override = None
        self.machine = None
        self.writes = []                 # (reg, value) in order
        self.bursts = []                 # (start reg, n bytes)
        self._burst = None

    def present(self) -> bool:
        if self.fault_nack:
            return False
        if self.dead_after_s is not None and self.machine is not None and \
                self.machine.now_s() >= self.dead_after_s:
            return False
        return True

    def start(self):
        self._end_burst()
        self.first = True

    def stop(self):
        self._end_burst()

    def _end_burst(self):
        if self._burst is not None:
            self.bursts.append(tuple(self._burst))
            self._burst = None

    def ack(self, addr_rw: int) -> bool:
        if addr_rw & 1:
            self._burst = [self.ptr, 0]
        return True

    def write(self, b: int) -> bool:
        if self.first:
            self.ptr = b
            self.first = False
            return True
        self.writes.append((self.ptr, b))
        self.store(self.ptr, b)
        self.ptr = self.next_addr(self.ptr)
        return True

    def read(self) -> int:
        v = self.load(self.ptr)
        if self._burst is not None:
            self._burst[1] += 1
        self.ptr = self.next_addr(self.ptr)
        return v

    def peek(self) -> int:
        return self.load_quiet(self.ptr)

    def load_quiet(self, reg: int) -> int:
        return self.regs[reg]

    # device specifics
    def store(self, reg: int, v: int) -> None:
        self.regs[reg] = v

    def load(self, reg: int) -> int:
        return self.regs[reg]

    def next_addr(self, reg: int) -> int:
        return (reg + 1) & 0xFF
