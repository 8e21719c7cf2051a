"""Differential check of the protocol decoders: every input of the libFuzzer corpora decoded by
the C decoder (proto_frame.c + protocol.c, host cffi build) and by the Python one (host/link
framing.py + codec.py), and the results compared.

    python fuzz/differential.py build/fuzz/corpus build/fuzz/wire_commands

Why a corpus run and not a libFuzzer target: libFuzzer cannot call the Python decoder, and the
inputs worth comparing are exactly the ones libFuzzer kept because they reached new C branches
(odd COBS codes, overruns, every message length, fuzzed command payloads inside valid frames);
random streams are already compared by tests/test_protocol_decoder.py (hypothesis). `make fuzz`
runs this after both harnesses; tests/test_fuzz_harness.py runs it on the seed corpora.

Compared, per input (a byte stream; fuzz_commands inputs as the wire bytes it built):
  * the decoded frames (type, payload) and the four drop counters, decision for decision;
  * every decoded frame unpacks in Python (codec.unpack) - the C decoder accepted its length;
  * SENSOR: the C proto_unpack_sensor values equal the Python fields bit for bit;
  * commands, through proto_handle_command on a fresh app: the ACK names the command and echoes
    the seq Python reads from the payload, and what an accepted SET_FEEDBACK, SET_CONTROLLER or
    SET_CALIBRATION put into the app is bit for bit what Python decodes from the same payload.
Exit status 0 when C and Python agree on every input, 1 otherwise (the first differing inputs are
copied to build/fuzz/diff-*).
"""
from __future__ import annotations

import shutil
import struct
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from codegen import protocol as spec  # noqa: E402
from host.link import framing  # noqa: E402
from host.link.codec import ProtocolError, unpack  # noqa: E402


def _bits(values) -> list[int]:
    return [struct.unpack("<I", struct.pack("<f", float(v)))[0] for v in values]


class _C:
    """The C side: decoder, SENSOR unpacking and the command handler (host cffi build)."""

    def __init__(self):
        from host.core import ffi, lib
        self.ffi, self.lib = ffi, lib

    def decode(self, data: bytes) -> tuple[list[tuple[int, bytes]], dict]:
        ffi, lib = self.ffi, self.lib
        d = ffi.new("proto_decoder_t *")
        m = ffi.new("proto_msg_t *")
        lib.proto_decoder_init(d)
        out = []
        for b in data:
            if lib.proto_decoder_feed(d, b, m):
                out.append((m.type, bytes(ffi.buffer(m.payload, m.len))))
        s = d.stats
        return out, {"frames_ok": s.frames_ok, "crc_errors": s.crc_errors,
                     "malformed": s.malformed, "overruns": s.overruns}

    def new_app(self):
        ffi, lib = self.ffi, self.lib
        prm = ffi.new("app_params_t *")
        lib.app_default_params(prm)
        app = ffi.new("app_t *")
        assert lib.app_init(app, prm, ffi.NULL) == 0
        return app

    def msg(self, t: int, payload: bytes):
        m = self.ffi.new("proto_msg_t *")
        m.type, m.len = t, len(payload)
        self.ffi.memmove(m.payload, payload, len(payload))
        return m


def compare(data: bytes, c: _C) -> list[str]:
    """Differences between the C and the Python decoding of one input (empty: they agree)."""
    problems = []
    c_frames, c_stats = c.decode(data)
    py = framing.Decoder()
    py_frames = py.feed(data)
    if c_frames != py_frames:
        problems.append(f"frames differ: C {len(c_frames)}, Python {len(py_frames)}")
    if c_stats != py.stats:
        problems.append(f"counters differ: C {c_stats}, Python {py.stats}")
    ffi, lib = c.ffi, c.lib
    app = c.new_app()
    ack = ffi.new("proto_msg_t *")
    for t, payload in c_frames:
        name = spec.BY_ID[t].name if t in spec.BY_ID else f"0x{t:02X}"
        try:
            p = unpack(t, payload)
        except ProtocolError as exc:
            problems.append(f"{name}: C accepted the frame, Python cannot unpack it: {exc}")
            continue
        m = c.msg(t, payload)
        if name == "SENSOR":
            tick = ffi.new("uint32_t *")
            imu = ffi.new("imu_sample_t *")
            enc = ffi.new("encoder_sample_t *")
            truth = ffi.new("float[3]")
            has = ffi.new("uint8_t *")
            if lib.proto_unpack_sensor(m, tick, imu, enc, truth, has) != 0:
                problems.append("SENSOR: Python unpacks it, C proto_unpack_sensor refuses it")
                continue
            c_vals = (list(imu.gyro_rad_s) + list(imu.accel_m_s2) + list(imu.mag_uT))
            same = (tick[0] == p["tick"] and _bits(c_vals) == _bits(p["imu"]) and
                    [enc.right_counts, enc.left_counts] == list(p["enc"]) and
                    _bits(truth) == _bits(p["truth"]) and
                    has[0] == (p["has_truth"] != 0))     # C normalises the flag to 0/1
            if not same:
                problems.append("SENSOR: C and Python read different values")
            continue
        if not lib.proto_handle_command(app, m, ack):
            continue
        if name == "HELLO_REQ":
            continue
        a = unpack(ack.type, bytes(ffi.buffer(ack.payload, ack.len)))
        if a["cmd"] != t or a["seq"] != p["seq"]:
            problems.append(f"{name}: ACK cmd/seq {a['cmd']}/{a['seq']}, Python reads "
                            f"{t}/{p['seq']}")
        if a["status"] != 0:
            continue
        if name == "SET_FEEDBACK" and app.prm.feedback != p["feedback"]:
            problems.append(f"SET_FEEDBACK: app uses {app.prm.feedback}, Python reads "
                            f"{p['feedback']}")
        if name == "SET_CONTROLLER" and app.prm.ctrl.kind != p["controller"]:
            problems.append(f"SET_CONTROLLER: app uses {app.prm.ctrl.kind}, Python reads "
                            f"{p['controller']}")
        if name == "SET_CALIBRATION":
            cal = app.prm.calib
            for key in ("accel_offset_m_s2", "gyro_offset_rad_s", "mag_hard_iron",
                        "mag_soft_iron_inv"):
                if _bits(getattr(cal, key)) != _bits(p[key]):
                    problems.append(f"SET_CALIBRATION.{key}: C and Python read different values")
    return problems


def inputs(dirs) -> list[Path]:
    files = []
    for d in dirs:
        files += sorted(p for p in Path(d).iterdir() if p.is_file())
    return files


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    c = _C()
    files = inputs(argv)
    bad = 0
    frames = 0
    for f in files:
        data = f.read_bytes()
        problems = compare(data, c)
        frames += len(framing.Decoder().feed(data))
        if problems:
            bad += 1
            if bad <= 5:
                dst = ROOT / "build" / "fuzz" / f"diff-{f.name}"
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(f, dst)
                print(f"differential: {f}: {'; '.join(problems)} (copied to {dst})",
                      file=sys.stderr)
    if bad:
        print(f"differential: C and Python DIFFER on {bad} of {len(files)} inputs",
              file=sys.stderr)
        return 1
    print(f"differential: {len(files)} inputs, {frames} frames: the C and the Python decoder "
          "agree on every frame, counter, SENSOR value and command field")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
