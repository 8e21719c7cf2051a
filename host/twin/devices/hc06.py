"""HC-06 Bluetooth SPP module on UART4 (hardware-notes 7: linvor firmware). Factory 9600 8N1.
While no Bluetooth link is up it is in AT mode: it collects a command for about 1 s after the
first byte (no line ending) and answers: AT -> OK, AT+BAUDn -> OK<baud> (n = 1..8 -> 1200 ..
115200, the new rate applies after the reply and is kept in its flash), AT+NAMExxx -> OKsetname
(a flash write), AT+PINdddd -> OKsetPIN, AT+VERSION -> linvorV1.8. With a link up it is
transparent: bytes pass both ways at the UART rate (the host side is a TCP socket here).
Not modelled: pairing, RF, the exact collection window (modelled as 1.0 s after the first byte).
"""
from __future__ import annotations

BAUDS = {1: 1200, 2: 2400, 3: 4800, 4: 9600, 5: 19200, 6: 38400, 7: 57600, 8: 115200}
WINDOW_S = 1.0


class Hc06:
    name = "HC-06"

    def __init__(self, baud: int = 9600, name: str = "linvor", present: bool = True):
        self.baud = baud
        self.bt_name = name
        self.present = present
        self.connected = False
        self.uart = None
        self.cmd = bytearray()
        self.cmd_t0 = None
        self.flash_writes = 0
        self.commands = []
        self.to_host = bytearray()     # transparent mode: bytes for the host
        self.sink = None               # callable(bytes) for the host side

    def receive(self, b: int, t: float) -> None:
        if not self.present:
            return
        if self.connected:
            if self.sink is not None:
                self.sink(bytes([b]))
            else:
                self.to_host.append(b)
            return
        if self.cmd_t0 is None:
            self.cmd_t0 = t
        self.cmd.append(b)

    def next_event_s(self):
        return None if self.cmd_t0 is None else self.cmd_t0 + WINDOW_S

    def advance(self, t: float) -> None:
        if self.cmd_t0 is None or t < self.cmd_t0 + WINDOW_S:
            return
        text = self.cmd.decode("latin-1")
        self.cmd.clear()
        tt = self.cmd_t0 + WINDOW_S
        self.cmd_t0 = None
        self.commands.append((tt, text))
        reply = None
        new_baud = None
        if text == "AT":
            reply = "OK"
        elif text.startswith("AT+BAUD") and text[7:].isdigit() and int(text[7:]) in BAUDS:
            new_baud = BAUDS[int(text[7:])]
            reply = f"OK{new_baud}"
            self.flash_writes += 1
        elif text.startswith("AT+NAME") and len(text) > 7:
            self.bt_name = text[7:]
            self.flash_writes += 1
            reply = "OKsetname"
        elif text.startswith("AT+PIN"):
            reply = "OKsetPIN"
            self.flash_writes += 1
        elif text == "AT+VERSION":
            reply = "linvorV1.8"
        if reply is not None and self.uart is not None:
            self.uart.inject(reply.encode(), self.baud, tt)
        if new_baud is not None:
            self.baud = new_baud

    def host_send(self, data: bytes) -> None:
        """Bytes from the host (Bluetooth side) towards the K64F."""
        if self.present and self.connected and self.uart is not None:
            self.uart.inject(data, self.baud)
