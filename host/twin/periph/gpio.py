"""GPIO ports A..E at 0x400FF000 + 0x40 n (RM chapter 55, General-Purpose Input/Output):
PDOR 0x00, PSOR 0x04, PCOR 0x08, PTOR 0x0C, PDIR 0x10 (read only), PDDR 0x14 (RM 55.2).
GPIO has no SIM clock gate of its own; a pin's PDIR reads its level only when the pin's PORT
mux is ALT1 (GPIO), else 0 (RM 55.2.5 / 11.4.1)."""
from __future__ import annotations

from .base import Periph


class Gpio(Periph):
    name = "GPIO"

    def __init__(self, ports):
        super().__init__(0x400FF000)
        self.ports = ports
        self.pdor = [0] * 5
        self.pddr = [0] * 5
        self.listeners = []         # callable(port, old pdor, new pdor, pddr)

    def read(self, off, size):
        p, r = off // 0x40, off % 0x40
        if p > 4:
            return 0
        if r == 0x00:
            return self.pdor[p]
        if r == 0x10:
            port = self.ports[p]
            v = 0
            for n in range(32):
                if port.mux(n) == 1:
                    lvl = (self.pdor[p] >> n & 1) if (self.pddr[p] >> n & 1) else port.level[n]
                    v |= lvl << n
            return v
        if r == 0x14:
            return self.pddr[p]
        return 0

    def write(self, off, size, value):
        p, r = off // 0x40, off % 0x40
        if p > 4:
            return
        old = self.pdor[p]
        self._write(p, r, value)
        for f in self.listeners:
            f(p, old, self.pdor[p], self.pddr[p])

    def _write(self, p, r, value):
        if r == 0x00:
            self.pdor[p] = value
        elif r == 0x04:
            self.pdor[p] |= value
        elif r == 0x08:
            self.pdor[p] &= ~value
        elif r == 0x0C:
            self.pdor[p] ^= value
        elif r == 0x14:
            self.pddr[p] = value

    def output(self, p: int, n: int) -> int:
        return self.pdor[p] >> n & 1
