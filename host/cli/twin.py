"""`twin`: the FRDM-K64F flash image (build/k64f/firmware.elf) run unchanged on the board twin
(emulated Cortex-M4F + peripheral models, host/twin), closed loop with host/sim's robot, or
serving its HC-06 side on a TCP socket for monitor / calibrate."""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

from host.errors import UserError

EPILOG = """\
The image boots on the twin (clock to PEE 120 MHz, pins, PIT, UARTs, I2C, sensors, HC-06 and
Roboteq set-up), then host/sim's plant closes the loop: the FXOS8700CQ/FXAS21002C models serve
the simulated sensor samples in their register formats, the encoder edges drive FTM2 and the
PTB2/PTB3 interrupts, and the wheel speeds are what the Roboteq model was commanded over UART3.
The run is configured through the HC-06 model exactly as a host configures the robot.
--json prints the same object as `simulate --json` (engine "twin"). --serve PORT instead runs
the robot standing on its wheels at real-time pace with the HC-06 on socket://127.0.0.1:PORT
(e.g. `python -m host monitor --port socket://127.0.0.1:PORT`). Exit status 2 on bad input."""


def register(sub) -> None:
    p = sub.add_parser("twin", help="the K64F image on the board twin, closed loop",
                       description="Runs build/k64f/firmware.elf unchanged on an emulated "
                       "FRDM-K64F (unicorn Cortex-M4F + register models of SIM, MCG, PORT, "
                       "PIT, FTM2, UART3/4, I2C1, the sensors, the Roboteq and the HC-06) in "
                       "closed loop with the simulated robot.", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="l-curves", metavar="NAME",
                   help="l-curves | square | s-curve (default l-curves)")
    p.add_argument("--controller", default="lqr", metavar="NAME", help="lqr | klancar")
    p.add_argument("--feedback", default="agm", metavar="NAME",
                   help="odometry | gm | agm (truth does not exist on a robot)")
    p.add_argument("--elf", default=None, metavar="FILE",
                   help="image to run (default build/k64f/firmware.elf)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--serve", type=int, default=None, metavar="PORT",
                   help="serve the HC-06 side on TCP PORT instead of a closed-loop run")
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help="--serve: stop after S simulated seconds (default: until interrupted)")
    p.add_argument("--config", metavar="FILE", default=None,
                   help="config file (default: codegen/robot.toml)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="noise seed (default: sim.seed of the config)")
    p.set_defaults(func=run_twin)


def _need_unicorn():
    try:
        import unicorn  # noqa: F401
        import elftools  # noqa: F401
    except ImportError:
        raise UserError("the board twin needs unicorn and pyelftools: "
                        ".venv/bin/pip install 'unicorn>=2.1,<2.2' pyelftools") from None


def _board(args, **kw):
    from pathlib import Path

    from host.twin.board import DEFAULT_ELF, Board

    elf = Path(args.elf) if args.elf else DEFAULT_ELF
    if not elf.exists():
        raise UserError(f"{elf} not found: build it with `make flash-ready`")
    return Board(elf, config=args.config, **kw)


def run_twin(args) -> int:
    _need_unicorn()
    from host.twin.machine import TwinFault
    try:
        return _run(args)
    except TwinFault as exc:
        # the image misbehaved on the twin (not a usage error): one line, status 1
        print(f"twin: {exc}", file=sys.stderr)
        return 1


def _run(args) -> int:
    if args.serve is not None:
        if not 0 < args.serve < 65536:
            raise UserError(f"--serve needs a TCP port 1..65535, got {args.serve}")
        return serve(_board(args), args.serve, args.seconds)
    from host.cli.simulate import check_run_args
    from host.sim import metrics as M
    from host.sim import runner as R
    from host.twin.app import TwinApp
    from host.core import params as P
    import numpy as np

    args.plot = None
    if args.feedback == "truth":
        raise UserError("--feedback truth exists only in simulation: the robot (and its twin) "
                        "have no true pose; choose odometry, gm or agm")
    cfg, _ = check_run_args(args)
    ref0 = np.asarray(cfg.trajectory(args.scenario).start, float)
    ps = P.load(cfg.path, controller=args.controller, feedback=args.feedback,
                trajectory=args.scenario)
    t0 = time.perf_counter()
    app = TwinApp(ps, pose0=ref0, board=_board(args), config=args.config)
    res = R.simulate(cfg, args.scenario, args.controller, args.feedback, seed=args.seed, app=app)
    res.engine = "twin"
    m = M.compute(res)
    wall = time.perf_counter() - t0
    if args.json:
        print(json.dumps(m))
        return 0
    b = app.board
    print(f"{args.scenario}, {args.controller}, feedback {args.feedback} on the K64F twin "
          f"(seed {res.seed}): boot {app.boot_s:.3f} s, {m['duration_s']:.1f} s simulated in "
          f"{wall:.1f} s wall ({m['duration_s'] / wall:.2f} simulated s per wall s)")
    print("\n".join(M.summary_lines(m)))
    print(f"  instructions executed      {b.m.stats.instructions}")
    if b.m.violations:
        print("  twin reports:")
        for v in b.m.violations[:20]:
            print(f"    {v}")
    return 0


def serve(board, port: int, seconds) -> int:
    """Real-time twin with a robot standing on the floor; HC-06 side on a TCP socket."""
    import socket

    import numpy as np

    board.boot()
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        srv.bind(("127.0.0.1", port))
    except OSError as exc:
        raise UserError(f"cannot listen on 127.0.0.1:{port}: {exc.strerror}") from None
    srv.listen(1)
    srv.setblocking(False)
    print(f"twin: HC-06 on socket://127.0.0.1:{port}", file=sys.stderr, flush=True)
    conn = None
    x = y = phi = 0.0
    wheel_ang = [0.0, 0.0]
    raw = board._raw_toml()
    rob = raw["robot"]
    r_m, b_m = float(rob["wheel_radius_m"]), float(rob["wheel_base_m"])
    cpr = float(rob["encoder_ppr"]) * float(rob["encoder_quadrature"])
    g, bh, bz = 9.80665, 20.0, -40.0
    dt = 0.02
    t_wall0, t_sim0 = time.monotonic(), board.m.now_s()
    try:
        while seconds is None or board.m.now_s() - t_sim0 < seconds:
            if conn is None:
                try:
                    conn, _ = srv.accept()
                    conn.setblocking(False)
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    board.hc06.connected = True
                    board.hc06.sink = lambda d: conn.sendall(d)
                except BlockingIOError:
                    pass
            if conn is not None:
                try:
                    data = conn.recv(4096)
                    if data == b"":
                        conn.close()
                        conn = None
                        board.hc06.connected = False
                        board.hc06.sink = None
                    else:
                        board.hc06.host_send(data)
                except BlockingIOError:
                    pass
            wr, wl = board.wheel_rad_s()
            v = r_m * (wr + wl) / 2.0
            w = r_m * (wr - wl) / b_m
            x += v * math.cos(phi) * dt
            y += v * math.sin(phi) * dt
            phi += w * dt
            wheel_ang[0] += wr * dt
            wheel_ang[1] += wl * dt
            enc = [int(math.floor(a * cpr / (2 * math.pi))) for a in wheel_ang]
            imu = np.array([0.0, 0.0, w, 0.0, 0.0, g, bh * math.cos(phi), -bh * math.sin(phi), bz])
            board.set_sample(imu, enc)
            board.run_tick()
            lag = (board.m.now_s() - t_sim0) - (time.monotonic() - t_wall0)
            if lag > 0:
                time.sleep(lag)
    except KeyboardInterrupt:
        pass
    finally:
        if conn is not None:
            conn.close()
        srv.close()
    return 0
