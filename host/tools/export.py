"""Export a telemetry log to MCAP (Foxglove Studio, PlotJuggler): `python -m host export
run.csv --mcap run.mcap`.

One channel per message type of the log: ``/telemetry`` (one TELEMETRY frame per message:
every CSV column under its own name, units in the names and in the schema) and, for a log
with a raw IMU stream beside it (``run.imu.csv``, 50 Hz), ``/imu_raw``. Messages are JSON
(message encoding ``json``) and each channel's schema is a JSON Schema (schema encoding
``jsonschema``) derived from codegen/protocol.py, with the unit of every property in its
description. Message ``log_time`` is the host receive time (the log's ``host_t_s`` from the
wall-clock time the log was created, when the sidecar knows it), ``publish_time`` the log's
sample time ``t_s`` from the same origin; ``sequence`` is the telemetry seq. The sidecar's
metadata (firmware, protocol, design hash, runs) is an MCAP metadata record ``nwmr``.
Non-finite values (a NaN cell) are JSON null.
"""
from __future__ import annotations

import datetime
import json
import math
from pathlib import Path

import numpy as np

from codegen import protocol as spec

from ..errors import UserError
from ..link import logfile as LF

TELEMETRY_TOPIC = "/telemetry"
IMU_TOPIC = "/imu_raw"
INT_COLUMNS_EXTRA = {"run"}


def _int_columns() -> set[str]:
    out = set(INT_COLUMNS_EXTRA)
    for f in spec.BY_NAME["TELEMETRY"].fields:
        if f.type != "f32":
            out.update(f.column_names())
    return out


def _docs() -> dict[str, str]:
    docs = dict(LF.TIME_DOC)
    for f in spec.BY_NAME["TELEMETRY"].fields:
        for c in f.column_names():
            docs.setdefault(c, f.doc or f.name)
    return docs


def json_schema(title: str, columns: list[str], units: dict[str, str],
                ints: set[str], docs: dict[str, str]) -> dict:
    """The JSON Schema of one message: an object with one property per column."""
    props = {}
    for c in columns:
        u = units.get(c, "")
        d = docs.get(c, "")
        props[c] = {"type": ["integer"] if c in ints else ["number", "null"],
                    "description": (d + (f" [{u}]" if u else "")).strip()}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "type": "object", "properties": props, "required": list(columns)}


def _origin_ns(meta: dict | None) -> int:
    """Wall-clock ns of host_t_s = 0: the sidecar's created_utc, else 0."""
    try:
        t = datetime.datetime.fromisoformat(str(meta["created_utc"]))
        return int(round(t.timestamp())) * 1_000_000_000
    except (TypeError, KeyError, ValueError):
        return 0


def _rows(path, cols, lines):
    """(line numbers, values) chunks of the named columns (NaN allowed), restricted to
    ``lines`` = (first, last) when given."""
    from codegen.csvlog import CsvError, CsvReader

    try:
        with CsvReader(path, cols, finite=(), float32=False) as rd:
            for ln, d in rd:
                if lines is not None:
                    keep = (ln >= lines[0]) & (ln <= lines[1])
                    ln, d = ln[keep], d[keep]
                if len(ln):
                    yield ln, d
    except CsvError as exc:
        raise LF.csv_error(path, exc) from None


def export_mcap(csv_path, mcap_path, run: int | None = None, progress=None) -> dict:
    """Writes the MCAP file (whole or not at all: host.outfile.AtomicFile). ``run``: only
    that run (host.link.logfile.select_run), None: every run. Returns a summary: channels,
    message counts, time span."""
    try:
        from mcap.well_known import MessageEncoding, SchemaEncoding
        from mcap.writer import CompressionType, Writer
    except ImportError:
        raise UserError("export --mcap needs the mcap package: pip install mcap") from None
    from ..outfile import AtomicFile

    csv_path = Path(csv_path)
    meta = LF.read_meta(csv_path)
    from codegen.csvlog import CsvError, CsvReader

    try:
        with CsvReader(csv_path, ["t_s"], finite=()) as rd:
            header = list(rd.header)
    except CsvError as exc:
        raise LF.csv_error(csv_path, exc) from None
    if "tick" not in header:
        raise UserError(f"{csv_path}: not a telemetry log (no tick column; export takes "
                        "a `monitor --log` CSV)")
    lines = None
    runs = LF.log_runs(csv_path)
    if run is not None:
        lines = LF.select_run(csv_path, run).lines
    # an old log has no run column: the run of each row from its lines
    starts = np.array([r.first_line for r in runs])
    numbers = np.array([r.number for r in runs])
    cols = [c for c in dict.fromkeys(header)]
    out_cols = cols if "run" in cols else cols[:2] + ["run"] + cols[2:]
    units = dict(LF.column_units(), **((meta or {}).get("columns") or {}))
    ints = _int_columns()
    docs = _docs()
    origin = _origin_ns(meta)
    try:
        import zstandard  # noqa: F401

        comp = CompressionType.ZSTD
    except ImportError:
        comp = CompressionType.NONE
    counts = {TELEMETRY_TOPIC: 0}
    span = [math.inf, -math.inf]
    with AtomicFile(mcap_path, "--mcap", binary=True) as af:
        w = Writer(af.f, compression=comp)
        w.start(profile="", library="nwmr host export")
        sid = w.register_schema(
            name="nwmr.Telemetry", encoding=SchemaEncoding.JSONSchema,
            data=json.dumps(json_schema("nwmr.Telemetry", out_cols, units, ints, docs)).encode())
        cid = w.register_channel(topic=TELEMETRY_TOPIC, message_encoding=MessageEncoding.JSON,
                                 schema_id=sid, metadata={"source": csv_path.name})
        has_host = "host_t_s" in cols
        idx = {c: j for j, c in enumerate(cols)}
        for ln, d in _rows(csv_path, cols, lines):
            rn = numbers[np.searchsorted(starts, ln, side="right") - 1]
            for i in range(len(ln)):
                row = d[i]
                msg = {}
                for c in out_cols:
                    if c == "run" and "run" not in idx:
                        msg[c] = int(rn[i])
                        continue
                    v = float(row[idx[c]])
                    if not math.isfinite(v):
                        msg[c] = None
                    elif c in ints:
                        msg[c] = int(v)
                    else:
                        msg[c] = v
                t_pub = msg.get("t_s")
                t_log = msg.get("host_t_s") if has_host else t_pub
                if t_log is None or t_pub is None:
                    raise UserError(f"{csv_path}: line {int(ln[i])}: no time (empty t_s or "
                                    "host_t_s)")
                lt = origin + int(round(t_log * 1e9))
                w.add_message(channel_id=cid, log_time=lt,
                              publish_time=origin + int(round(t_pub * 1e9)),
                              data=json.dumps(msg, separators=(",", ":")).encode(),
                              sequence=int(msg.get("seq") or 0) & 0xFFFFFFFF)
                counts[TELEMETRY_TOPIC] += 1
                span[0], span[1] = min(span[0], lt), max(span[1], lt)
            if progress is not None:
                progress(counts[TELEMETRY_TOPIC])
        imu = LF.imu_stream_path(csv_path)
        if imu.is_file():
            counts[IMU_TOPIC] = _export_imu(w, imu, lines, origin, span, run)
        if meta is not None:
            w.add_metadata("nwmr", {k: (v if isinstance(v, str) else json.dumps(v))
                                    for k, v in meta.items() if k != "config"})
        w.finish()
    return {"file": str(csv_path), "mcap": str(mcap_path), "channels": counts,
            "messages": sum(counts.values()),
            "log_time_ns": [span[0], span[1]] if counts[TELEMETRY_TOPIC] else None,
            "run": run}


def _export_imu(w, path, lines, origin, span, run) -> int:
    """The /imu_raw channel from the raw IMU stream file (t_s, host_t_s, run, tick, gx..mz)."""
    from mcap.well_known import MessageEncoding, SchemaEncoding

    cols = LF.IMU_STREAM_COLUMNS
    units = LF._imu_units()
    ints = {"run", "tick"}
    sid = w.register_schema(name="nwmr.ImuRaw", encoding=SchemaEncoding.JSONSchema,
                            data=json.dumps(json_schema("nwmr.ImuRaw", cols, units, ints,
                                                        LF.TIME_DOC)).encode())
    cid = w.register_channel(topic=IMU_TOPIC, message_encoding=MessageEncoding.JSON,
                             schema_id=sid, metadata={"source": Path(path).name})
    n = 0
    for _ln, d in _rows(path, cols, None):
        for row in d:
            if run is not None and int(row[2]) != run:
                continue
            msg = {c: (int(v) if c in ints else float(v)) if math.isfinite(v) else None
                   for c, v in zip(cols, row.tolist())}
            lt = origin + int(round(msg["host_t_s"] * 1e9))
            w.add_message(channel_id=cid, log_time=lt,
                          publish_time=origin + int(round(msg["t_s"] * 1e9)),
                          data=json.dumps(msg, separators=(",", ":")).encode(), sequence=n)
            n += 1
            span[0], span[1] = min(span[0], lt), max(span[1], lt)
    return n
