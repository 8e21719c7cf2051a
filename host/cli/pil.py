"""`python -m host pil`: processor-in-the-loop run of a thesis scenario. The plant, sensors and
disturbances are host/sim's (the same as `simulate`); the core is the firmware image running in
QEMU (mps2-an386, Cortex-M4F), reached over the serial protocol: one SENSOR frame per 50 Hz
sample, one TELEMETRY frame back. Prints the same metrics and writes the same figures as
`simulate`; --compare also runs the host build of the core on the same streams and reports how
far the two are apart (bit for bit when the firmware was built from this tree's config).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


ROOT = Path(__file__).resolve().parents[2]
COMPARE_FIELDS = ("pose_fb", "pose_ref", "pose_odo", "yaw_rad", "mag_yaw_rad", "gyro_yaw_rad",
                  "roll_rad", "pitch_rad", "accel_disp_m", "e", "v_m_s", "w_rad_s", "wheel_rad_s",
                  "state", "faults", "saturated", "control_ran", "tick")


def compare_records(pil: np.ndarray, host: np.ndarray) -> dict:
    """Per field: max |difference| and whether the float32 bits are identical."""
    out = {}
    for f in COMPARE_FIELDS:
        a = np.asarray(pil[f])
        b = np.asarray(host[f]).astype(a.dtype)
        if a.dtype.kind == "f":
            same_bits = bool(np.array_equal(a.view(np.uint32), b.view(np.uint32)))
            diff = float(np.nanmax(np.abs(a.astype(float) - b.astype(float)))) if a.size else 0.0
        else:
            same_bits = bool(np.array_equal(a, b))
            diff = float(np.max(np.abs(a.astype(np.int64) - b.astype(np.int64)))) if a.size else 0.0
        out[f] = {"max_abs_diff": diff, "bit_identical": same_bits}
    out["all_bit_identical"] = all(v["bit_identical"] for v in out.values() if isinstance(v, dict))
    return out


def design_hash_local() -> int | None:
    from .monitor import design_hash_local as d

    return d()


def run_pil(args) -> int:
    from host.core import params as P
    from host.sim import metrics as M
    from host.sim import runner as R

    from .simulate import check_run_args
    from ..link.pil import PilApp, Qemu
    from ..link.safety import MotionGuard

    cfg, plot_dir = check_run_args(args)
    ps = P.load(args.config, controller=args.controller, feedback=args.feedback,
                trajectory=args.scenario)

    qemu = None
    try:
        if args.port:
            from ..link import Link

            link = Link(args.port, config=args.config)
        else:
            qemu = Qemu(args.elf, args.qemu, config=args.config)
            link = qemu.connect()
        try:
            t_boot = time.perf_counter()
            app = PilApp(link, ps, local_design_hash=design_hash_local(), config=args.config)
            if not app.design_matches and not args.json:
                print(f"warning: the target was built from design 0x{app.hello['design_hash']:08X}"
                      f", this tree is 0x{design_hash_local():08X}: its gains and filters may "
                      "differ from `simulate` (make mps2)", file=sys.stderr)

            def progress(frac: float) -> None:
                if not args.json:
                    print(f"  pil {frac * 100:3.0f} %  ({app.round_trips} samples, "
                          f"{time.perf_counter() - t_boot:.1f} s)", file=sys.stderr, flush=True)

            # STOP on every exit the host can catch (end, Ctrl-C, SIGTERM, SIGHUP, errors).
            with MotionGuard(link):
                res = R.simulate(cfg, args.scenario, args.controller, args.feedback,
                                 seed=args.seed, app=app, progress=progress)
        finally:
            link.close()
    finally:
        if qemu is not None:
            qemu.close()
    res.engine = "pil"
    m = M.compute(res)
    m["pil"] = {"target": "qemu mps2-an386" if qemu else args.port,
                "board_id": app.hello["board_id"],
                "design_hash": f"0x{app.hello['design_hash']:08X}",
                "design_matches": app.design_matches, "samples": app.round_trips,
                "round_trip_ms": round(1000 * app.wall_s / max(app.round_trips, 1), 3)}
    if args.compare:
        host_res = R.simulate(cfg, args.scenario, args.controller, args.feedback, seed=res.seed,
                              engine="core")
        m["compare_host_core"] = compare_records(res.rec, host_res.rec)
    if plot_dir is not None:
        from host.tools import plots
        m["plots"] = [str(p) for p in plots.run_figures(res, plot_dir)]
    if args.json:
        print(json.dumps(m))
        return 0
    print(f"{args.scenario}, {args.controller}, feedback {args.feedback}, PIL on "
          f"{m['pil']['target']}, seed {res.seed}: {m['duration_s']:.1f} s simulated, "
          f"{app.round_trips} samples, {m['pil']['round_trip_ms']:.2f} ms per sample")
    print("\n".join(M.summary_lines(m)))
    if args.compare:
        c = m["compare_host_core"]
        if c["all_bit_identical"]:
            print("  host C core on the same streams: bit-identical in every compared field")
        else:
            worst = {k: v["max_abs_diff"] for k, v in c.items() if isinstance(v, dict)
                     and not v["bit_identical"]}
            print(f"  host C core on the same streams: differs in {worst}")
    for p in m.get("plots", []):
        print(f"  wrote {p}")
    return 0


def register(subparsers):
    p = subparsers.add_parser(
        "pil", help="processor-in-the-loop run: the simulation drives the firmware in QEMU",
        description="Run a thesis scenario with the firmware image in the loop: host/sim "
        "computes the plant, sensors and disturbances, qemu-system-arm -M mps2-an386 runs "
        "build/mps2/firmware-pil.elf, and the two talk the serial protocol over a TCP socket "
        "(one SENSOR frame per 50 Hz sample, one TELEMETRY frame back). Prints the metrics of "
        "`simulate`; --plot writes its figures. Fields telemetry does not carry (pose_gm, "
        "pose_agm, accel_nav, feedforward) are NaN, so those curves are missing from the "
        "figures. Exit status 2 when QEMU or the image is missing or the target stops answering.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="l-curves", metavar="NAME",
                   help="l-curves | square | s-curve (default l-curves)")
    p.add_argument("--controller", default="lqr", metavar="NAME", help="lqr | klancar (default lqr)")
    p.add_argument("--feedback", default="agm", metavar="NAME",
                   help="odometry | gm | agm | truth | ekf (default agm)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="noise seed (default: sim.seed of the config)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--plot", metavar="DIR", help="write the run's figures as PNG into DIR")
    p.add_argument("--qemu", metavar="PATH", help="qemu-system-arm to use (default: from PATH)")
    p.add_argument("--elf", metavar="FILE", default=str(ROOT / "build" / "mps2" / "firmware-pil.elf"),
                   help="PIL image (default build/mps2/firmware-pil.elf; `make mps2` builds it)")
    p.add_argument("--port", metavar="URL",
                   help="talk to an already running PIL target at this pyserial URL instead of "
                        "starting QEMU (e.g. socket://127.0.0.1:5555)")
    p.add_argument("--compare", action="store_true",
                   help="also run the host C core on the same sensor streams and report the "
                        "largest difference per field")
    p.add_argument("--config", metavar="FILE", default=None,
                   help="config file (default: codegen/robot.toml)")
    p.set_defaults(func=run_pil)
    return p
