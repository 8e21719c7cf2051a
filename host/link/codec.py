"""Message payloads: struct layouts built from codegen/protocol.py at import time.

``pack("START", seq=3)`` -> (type, payload bytes); ``unpack(type, payload)`` -> Packet. Array
fields are tuples, char fields str, the repeated tail of LOAD_TRAJECTORY a list of dicts under
``segments`` (``n`` is filled in by pack when omitted).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from codegen import protocol as spec


class ProtocolError(ValueError):
    """A payload that does not match the layout of its type."""


@dataclass(frozen=True)
class Packet:
    """One decoded message."""

    type: int
    name: str
    fields: dict
    # host monotonic time (time.monotonic()) when the link decoded it; None when not received
    rx_s: float | None = field(default=None, compare=False)

    def __getitem__(self, key):
        return self.fields[key]

    def get(self, key, default=None):
        return self.fields.get(key, default)


class _Codec:
    def __init__(self, m: spec.Message):
        self.m = m
        self.struct = struct.Struct(m.fmt)
        self.tail_struct = struct.Struct(m.tail_fmt) if m.tail else None
        assert self.struct.size == m.base_len

    def pack(self, fields: dict) -> bytes:
        m = self.m
        values = []
        extra = set(fields) - {f.name for f in m.fields} - ({"segments"} if m.tail else set())
        if extra:
            raise ValueError(f"{m.name}: unknown fields {sorted(extra)}")
        segments = list(fields.get("segments", ())) if m.tail else []
        for f in m.fields:
            if f.name == m.tail_count and f.name not in fields:
                v = len(segments)
            elif f.name not in fields:
                raise ValueError(f"{m.name}: missing field {f.name!r}")
            else:
                v = fields[f.name]
            if f.type == "char":
                values.append(str(v).encode()[:f.count])
            elif f.count == 1:
                values.append(v)
            else:
                v = list(v)
                if len(v) != f.count:
                    raise ValueError(f"{m.name}.{f.name}: {len(v)} values, layout has {f.count}")
                values.extend(v)
        try:
            out = self.struct.pack(*values)
            for seg in segments:
                if isinstance(seg, dict):
                    seg = [seg[f.name] for f in m.tail]
                out += self.tail_struct.pack(*seg)
        except struct.error as exc:
            raise ValueError(f"{m.name}: {exc}") from None
        if len(out) > spec.MAX_PAYLOAD:
            raise ValueError(f"{m.name}: {len(out)} bytes exceed {spec.MAX_PAYLOAD} "
                             f"(at most {m.tail_max} segments per frame)")
        return out

    def unpack(self, payload: bytes) -> Packet:
        m = self.m
        if not m.valid_len(len(payload)):
            raise ProtocolError(f"{m.name}: payload of {len(payload)} bytes, layout wants "
                                f"{m.base_len}" + (f" + k x {m.tail_len}" if m.tail else ""))
        flat = self.struct.unpack_from(payload, 0)
        fields, i = {}, 0
        for f in m.fields:
            if f.type == "char":
                fields[f.name] = flat[i].split(b"\0", 1)[0].decode("ascii", "replace")
                i += 1
            elif f.count == 1:
                fields[f.name] = flat[i]
                i += 1
            else:
                fields[f.name] = tuple(flat[i:i + f.count])
                i += f.count
        if m.tail:
            segs = []
            for off in range(m.base_len, len(payload), m.tail_len):
                vals = self.tail_struct.unpack_from(payload, off)
                segs.append({f.name: v for f, v in zip(m.tail, vals)})
            fields["segments"] = segs
        return Packet(m.id, m.name, fields)


CODECS = {m.name: _Codec(m) for m in spec.MESSAGES}
_BY_ID = {m.id: CODECS[m.name] for m in spec.MESSAGES}


def pack(name: str, **fields) -> tuple[int, bytes]:
    """(type id, payload) of message ``name``. ValueError for a wrong field set or value."""
    try:
        codec = CODECS[name]
    except KeyError:
        raise ValueError(f"unknown message {name!r}") from None
    return codec.m.id, codec.pack(fields)


def unpack(msg_type: int, payload: bytes) -> Packet:
    """Decode one payload. ProtocolError for an unknown type or a wrong length."""
    codec = _BY_ID.get(msg_type)
    if codec is None:
        raise ProtocolError(f"unknown message type 0x{msg_type:02X}")
    return codec.unpack(bytes(payload))


TELEMETRY = spec.BY_NAME["TELEMETRY"]


def telemetry_columns() -> list[str]:
    """CSV column names of every TELEMETRY field, arrays expanded (units in the names)."""
    cols = []
    for f in TELEMETRY.fields:
        cols.extend(f.column_names())
    return cols


def telemetry_row(p: Packet) -> list:
    """The values of telemetry_columns() for one TELEMETRY packet."""
    row = []
    for f in TELEMETRY.fields:
        v = p.fields[f.name]
        if isinstance(v, tuple):
            row.extend(v)
        else:
            row.append(v)
    return row


def float32(x: float) -> float:
    """x rounded to float32 (what survives a trip over the wire)."""
    return struct.unpack("<f", struct.pack("<f", x))[0] if math.isfinite(x) else x
