"""Write a seed corpus for fuzz_decoder: one valid frame of every message type (built by the
independent Python encoder, host/link), a few multi-frame streams and some damaged ones.

    python fuzz/seed_corpus.py build/fuzz/corpus
"""
from __future__ import annotations

import random
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from codegen import protocol as spec  # noqa: E402
from host.link import framing  # noqa: E402
from host.link.codec import pack  # noqa: E402

SAMPLES = {
    "HELLO": dict(proto_version=1, board_id=0, seq=0, schema_hash=spec.schema_hash_u32(),
                  design_hash=1, generator_version="0.1.0"),
    "ACK": dict(cmd=0x11, status=0, seq=1),
    "HELLO_REQ": dict(seq=1), "START": dict(seq=2), "STOP": dict(seq=3),
    "RESET_FAULT": dict(seq=4), "SET_FEEDBACK": dict(seq=5, feedback=1),
    "SET_CONTROLLER": dict(seq=6, controller=1),
    "LOAD_TRAJECTORY": dict(seq=7, start_pose=(0, 0, 0),
                            segments=[(0, 28, 0.1, 0), (1.57, 9, 0.1, 0), (-1.57, 28, 0.1, 0)]),
    "SET_CALIBRATION": dict(seq=8, accel_offset_m_s2=(0, 0, 0.1), gyro_offset_rad_s=(0, 0, 0),
                            mag_hard_iron=(10, 20, 30),
                            mag_soft_iron_inv=(1, 0, 0, 0, 1, 0, 0, 0, 1)),
    "SPIN": dict(seq=9, w_rad_s=0.4, duration_s=2.0),
    "SENSOR": dict(tick=0, imu=(0, 0, 0.01, 0, 0, 9.8, 20, 0, -40), enc=(0, 0),
                   truth=(0, 0, 0), has_truth=1),
}


def main(out: str) -> int:
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    frames = {}
    for m in spec.MESSAGES:
        fields = SAMPLES.get(m.name)
        if fields is None:
            payload = bytes(m.base_len)
            frames[m.name] = framing.frame(m.id, payload)
        else:
            frames[m.name] = framing.frame(*pack(m.name, **fields))
    for name, f in frames.items():
        (d / f"seed_{name.lower()}").write_bytes(f)
    rnd = random.Random(5)
    stream = b"".join(frames[n] for n in ("START", "SENSOR", "SENSOR", "SPIN", "STOP"))
    (d / "seed_stream").write_bytes(stream)
    damaged = bytearray(stream)
    for _ in range(5):
        damaged[rnd.randrange(len(damaged))] ^= 1 << rnd.randrange(8)
    (d / "seed_damaged").write_bytes(bytes(damaged))
    (d / "seed_truncated").write_bytes(stream[: len(stream) // 2] + b"\x00" + frames["STOP"])
    print(f"seed corpus: {len(list(d.iterdir()))} files in {d}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "build" / "fuzz" / "corpus")))
