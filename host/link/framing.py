"""COBS framing with CRC-16/CCITT-FALSE, and a stream decoder that survives any byte stream.

Frame: COBS(type | payload | crc16-le) + 0x00, crc over type + payload (poly 0x1021, init 0xFFFF,
no reflection, no final xor; check value of b"123456789" is 0x29B1). The decoder mirrors the C one
(firmware/core/src/proto_frame.c) decision for decision, including which proto_stats_t counter a
dropped frame goes to, so the two can be compared on the same random streams.
"""
from __future__ import annotations

from codegen import protocol as spec

MAX_PAYLOAD = spec.MAX_PAYLOAD
RAW_MAX = 1 + MAX_PAYLOAD + 2
# PROTO_MAX_FRAME of protocol.h: encoded bytes + delimiter.
MAX_FRAME = RAW_MAX + RAW_MAX // 254 + 1 + 1
MAX_ENCODED = MAX_FRAME - 1     # longest run of non-zero bytes a valid frame can have


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of data, continuing from crc."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


class CobsError(ValueError):
    """The bytes are not a valid COBS encoding."""


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode data (any length); the result contains no zero byte. No delimiter added."""
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of cobs_encode (without the delimiter). Raises CobsError."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        i += 1
        if code == 0 or i + code - 1 > n:
            raise CobsError(f"code byte {code} at {i - 1} runs past the end ({n} bytes)")
        out += data[i:i + code - 1]
        i += code - 1
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def frame(msg_type: int, payload: bytes) -> bytes:
    """The wire bytes of one message, delimiter included."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    raw = bytes([msg_type]) + bytes(payload)
    crc = crc16(raw)
    return cobs_encode(raw + bytes([crc & 0xFF, crc >> 8])) + b"\x00"


def encode_message(name: str, **fields) -> bytes:
    """frame(pack(name, **fields))."""
    from .codec import pack

    t, payload = pack(name, **fields)
    return frame(t, payload)


def valid_length(msg_type: int, length: int) -> bool:
    m = spec.BY_ID.get(msg_type)
    return m is not None and m.valid_len(length)


class Decoder:
    """Feed any bytes; get back the (type, payload) of each valid frame. Never raises.

    Drops, exactly as the C decoder counts them: ``crc_errors`` (checksum mismatch),
    ``malformed`` (bad COBS, shorter than type + crc, unknown type, wrong length for the type),
    ``overruns`` (more than MAX_ENCODED bytes before a delimiter). Resynchronises at every 0x00.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overrun = False
        self.frames_ok = 0
        self.crc_errors = 0
        self.malformed = 0
        self.overruns = 0
        self.bytes_in = 0
        # The last frame whose checksum was right but whose type or length was not ours: a
        # firmware speaking another protocol version looks exactly like this.
        self.last_foreign: tuple[int, bytes] | None = None

    @property
    def stats(self) -> dict:
        return {"frames_ok": self.frames_ok, "crc_errors": self.crc_errors,
                "malformed": self.malformed, "overruns": self.overruns}

    @property
    def errors(self) -> int:
        return self.crc_errors + self.malformed + self.overruns

    def _append(self, chunk: bytes) -> None:
        if self._overrun:
            return
        if len(self._buf) + len(chunk) > MAX_ENCODED:
            self._overrun = True        # bounded memory: drop the rest of this frame
            self._buf.clear()
        else:
            self._buf += chunk

    def _finish(self) -> tuple[int, bytes] | None:
        if self._overrun:
            self._overrun = False
            self.overruns += 1
            return None
        if not self._buf:
            return None                 # idle delimiters lose nothing
        data = bytes(self._buf)
        self._buf.clear()
        try:
            raw = cobs_decode(data)
        except CobsError:
            self.malformed += 1
            return None
        if len(raw) < 3:
            self.malformed += 1
            return None
        if crc16(raw[:-2]) != (raw[-2] | (raw[-1] << 8)):
            self.crc_errors += 1
            return None
        if not valid_length(raw[0], len(raw) - 3):
            self.malformed += 1
            self.last_foreign = (raw[0], raw[1:-2])
            return None
        self.frames_ok += 1
        return raw[0], raw[1:-2]

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        out = []
        self.bytes_in += len(data)
        start = 0
        while True:
            z = data.find(0, start)
            if z < 0:
                if start < len(data):
                    self._append(data[start:])
                return out
            if z > start:
                self._append(data[start:z])
            got = self._finish()
            if got is not None:
                out.append(got)
            start = z + 1
