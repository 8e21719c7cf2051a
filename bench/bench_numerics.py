"""Figures for the numerics layer (fw_math, arm_mat_*): accuracy against numpy float64,
host call rate, agreement with cmsisdsp, and an instruction-count proxy on the emulated
Cortex-M4F. Prints figures; asserts nothing (the tests do that).

    .venv/bin/python bench/bench_numerics.py [--no-qemu]
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.core import ffi, lib  # noqa: E402


def accuracy() -> None:
    rng = np.random.default_rng(0)
    print("accuracy against numpy float64 (max abs error, float32 input):")
    for name, f, ref, xs in (
        ("fw_sinf |x|<=100", lib.fw_sinf, np.sin, np.linspace(-100, 100, 400_001)),
        ("fw_cosf |x|<=100", lib.fw_cosf, np.cos, np.linspace(-100, 100, 400_001)),
        ("fw_sinf |x|<=1e5", lib.fw_sinf, np.sin, rng.uniform(-1e5, 1e5, 200_000)),
        ("fw_cosf |x|<=1e5", lib.fw_cosf, np.cos, rng.uniform(-1e5, 1e5, 200_000)),
        ("fw_atanf", lib.fw_atanf, np.arctan, np.tan(rng.uniform(-1.57, 1.57, 200_000))),
    ):
        x32 = np.asarray(xs, dtype=np.float32)
        got = np.array([f(float(v)) for v in x32])
        err = np.abs(got - ref(x32.astype(np.float64)))
        print(f"  {name:22s} {err.max():.3g}  (at x = {x32[err.argmax()]:.9g})")
    th = rng.uniform(-np.pi, np.pi, 300_000)
    r = 10.0 ** rng.uniform(-20, 20, th.size)
    y = (r * np.sin(th)).astype(np.float32)
    x = (r * np.cos(th)).astype(np.float32)
    got = np.array([lib.fw_atan2f(float(a), float(b)) for a, b in zip(y, x)])
    err = np.abs(got - np.arctan2(y.astype(float), x.astype(float)))
    print(f"  {'fw_atan2f':22s} {err.max():.3g}")
    try:
        import cmsisdsp
        xs = np.linspace(-100, 100, 100_001).astype(np.float32)
        got = np.array([cmsisdsp.arm_sin_f32(float(v)) for v in xs])
        print(f"  {'(cmsisdsp arm_sin_f32)':22s} {np.abs(got - np.sin(xs.astype(float))).max():.3g}"
              "  for comparison: table + linear interpolation")
    except ImportError:
        pass


def host_rate() -> None:
    n = 200_000
    xs = np.linspace(-10, 10, n).astype(np.float32).tolist()
    print("host call rate through cffi (includes Python call overhead):")
    for name, f in (("fw_sinf", lib.fw_sinf), ("fw_sqrtf", lib.fw_sqrtf)):
        t = time.perf_counter()
        for v in xs:
            f(v)
        print(f"  {name:10s} {(time.perf_counter() - t) / n * 1e9:.0f} ns/call")


def cmsis_agreement() -> None:
    try:
        import cmsisdsp
    except ImportError:
        print("cmsisdsp not installed: agreement skipped")
        return
    rng = np.random.default_rng(1)
    same = total = 0
    for _ in range(2000):
        m, k, p = rng.integers(1, 7, 3)
        a = rng.standard_normal((m, k)).astype(np.float32)
        b = rng.standard_normal((k, p)).astype(np.float32)
        ca = ffi.cast("float *", ffi.from_buffer(a))
        cb = ffi.cast("float *", ffi.from_buffer(b))
        out = np.zeros((m, p), np.float32)
        A = ffi.new("arm_matrix_instance_f32 *", [m, k, ca])
        B = ffi.new("arm_matrix_instance_f32 *", [k, p, cb])
        C = ffi.new("arm_matrix_instance_f32 *", [m, p, ffi.cast("float *", ffi.from_buffer(out))])
        lib.arm_mat_mult_f32(A, B, C)
        _, ref = cmsisdsp.arm_mat_mult_f32(a, b)
        same += int(np.array_equal(out.view(np.uint32), np.asarray(ref, np.float32).view(np.uint32)))
        total += 1
    print(f"arm_mat_mult_f32 bit-identical to cmsisdsp: {same}/{total} random products (1..6)")


def qemu_counts() -> None:
    gcc, qemu = shutil.which("arm-none-eabi-gcc"), shutil.which("qemu-system-arm")
    if not gcc or not qemu:
        print("arm-none-eabi-gcc/qemu-system-arm missing: M4 counts skipped")
        return
    core = ROOT / "firmware" / "core"
    qd = ROOT / "tests" / "qemu_fwmath"
    with tempfile.TemporaryDirectory() as tmp:
        elf = Path(tmp) / "bench.elf"
        subprocess.run([gcc, "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
                        "-O2", "-ffp-contract=off", "-fno-math-errno", "-std=c99",
                        f"-I{core / 'include'}", "-nostdlib", "-T", str(qd / "link.ld"),
                        str(qd / "startup.S"), str(ROOT / "bench" / "bench_numerics_m4.c"),
                        str(core / "src" / "fw_math.c"),
                        *sorted(str(p) for p in (core / "src").glob("arm_mat_*.c")),
                        "-lgcc", "-o", str(elf)], check=True)
        run = subprocess.run([qemu, "-M", "mps2-an386", "-display", "none", "-serial", "null",
                              "-monitor", "none", "-icount", "shift=0",
                              "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)],
                             capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    rows = [ln.split() for ln in (run.stdout + run.stderr).splitlines() if len(ln.split()) == 2]
    print("Cortex-M4F (QEMU icount, ~40 instructions per SysTick count; per call, loop and "
          "source-copy overhead subtracted):")
    per_call = [(name, int(ticks) * 40 / 1000) for name, ticks in rows]
    loop = dict(per_call).get("loop_overhead", 0.0)
    for i, (name, v) in enumerate(per_call):
        if name in ("loop_overhead", "copy_overhead"):
            continue
        if name.startswith("mat_inverse") and i + 1 < len(per_call):
            v -= per_call[i + 1][1] - loop      # the copy loop measured right after
        print(f"  {name:18s} ~{v - loop:5.0f} instructions")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-qemu", action="store_true", help="skip the emulated Cortex-M4F counts")
    args = ap.parse_args()
    accuracy()
    host_rate()
    cmsis_agreement()
    if not args.no_qemu:
        qemu_counts()
    return 0


if __name__ == "__main__":
    sys.exit(main())
