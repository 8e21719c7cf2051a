"""host.link: the Python side of the serial protocol (independent of the C implementation).

    from host.link import Link, pack, unpack, frame, Decoder

``codec`` builds the struct layouts from codegen/protocol.py at import time; ``framing`` is COBS +
CRC-16/CCITT-FALSE and the resynchronising stream decoder; ``link.Link`` talks to a device over any
pyserial URL (/dev/ttyUSB0, /dev/rfcomm0, socket://host:port, loop://, a pty).
"""
from .codec import Packet, pack, unpack, telemetry_columns, telemetry_row, ProtocolError
from .framing import Decoder, frame, encode_message, crc16, cobs_encode, cobs_decode, CobsError
from .link import Link, LinkError, PortError, LinkTimeout, ProtocolMismatch, CommandRejected

__all__ = [
    "Packet", "pack", "unpack", "telemetry_columns", "telemetry_row", "ProtocolError",
    "Decoder", "frame", "encode_message", "crc16", "cobs_encode", "cobs_decode", "CobsError",
    "Link", "LinkError", "PortError", "LinkTimeout", "ProtocolMismatch", "CommandRejected",
]
