"""The library behind `twin` (argparse side: host/cli/twin.py): the FRDM-K64F flash image (build/k64f/firmware.elf) run unchanged on the board twin
(emulated Cortex-M4F + peripheral models, host/twin), closed loop with host/sim's robot, or
serving its HC-06 side on a TCP socket for monitor / calibrate."""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

from host.errors import UserError


@dataclass
class TwinOptions:
    """A twin run (the flags of `python -m host twin`, same names and defaults)."""
    scenario: str = "l-curves"
    controller: str = "lqr"
    feedback: str = "agm"               # a robot's feedback (truth does not exist on it)
    elf: str | None = None              # default build/k64f/firmware.elf
    serve: int | None = None            # serve the HC-06 side on this TCP port instead
    seconds: float | None = None        # simulated seconds (--serve: None until interrupted;
                                        # closed loop: None = the whole scenario)
    foxglove: int | None = None         # --serve: a live Foxglove view on this port
    config: str | None = None
    seed: int | None = None
    inject: list | None = None          # ["KIND@SECONDS", ...] (host/twin/inject.py)
    plot: None = None                   # (no figures on the twin)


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


def twin(args: TwinOptions):
    """A closed-loop run: the metrics of `twin --json` plus "text" (the printed lines); with
    args.serve, serves until args.seconds and returns 0. TwinFault: exit status 1 (one line)."""
    _need_unicorn()
    return _run(args)


def _run(args) -> int:
    if args.inject and args.serve is not None:
        raise UserError("--inject needs a closed-loop run: not with --serve")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UserError(f"--duration must be finite and > 0 s, got {args.seconds}")
    if args.serve is not None:
        if not 0 < args.serve < 65536:
            raise UserError(f"--serve needs a TCP port 1..65535, got {args.serve}")
        live = None
        if args.foxglove is not None:
            from .foxglove_live import LiveView
            live = LiveView(args.foxglove)
            live.announce()
        try:
            return serve(_board(args), args.serve, args.seconds, live)
        finally:
            if live is not None:
                live.close()
    from host.sim import metrics
    from host.twin import inject

    t0 = time.perf_counter()
    m, res, app = closed_loop(args)
    wall = time.perf_counter() - t0
    text = []
    b = app.board
    text.append(f"{args.scenario}, {args.controller}, feedback {args.feedback} on the K64F twin "
                f"(seed {res.seed}): boot {app.boot_s:.3f} s, {m['duration_s']:.1f} s simulated in "
                f"{wall:.1f} s wall ({m['duration_s'] / wall:.2f} simulated s per wall s)")
    text.extend(metrics.summary_lines(m))
    text.append(f"  instructions executed      {b.m.stats.instructions}")
    for j in m.get("injections", ()):
        text.append("  " + inject.describe(j))
    if b.m.violations:
        text.append("  twin reports:")
        for v in b.m.violations[:20]:
            text.append(f"    {v}")
    return dict(m, text=text)


def closed_loop(args: TwinOptions):
    """The closed-loop run of `twin` (not --serve): (metrics with "injections" when args.inject,
    the host.sim SimResult, the TwinApp)."""
    cfg, app, injections = prepare_closed_loop(args)
    return finish_closed_loop(args, cfg, app, injections)


def prepare_closed_loop(args: TwinOptions):
    """closed_loop's set-up, before the run: (SimConfig, booted TwinApp, parsed injections, their
    Injector hooked into app.pre_tick). A hook put before it at app.pre_tick[0] sees each sample
    index first (tests/twin_fanout.py forks the run there)."""
    from host.tools.simulate import check_run_args
    from host.twin.app import TwinApp
    from host.twin import inject
    from host.core import params
    import numpy as np

    _need_unicorn()
    if args.feedback == "truth":
        raise UserError("--feedback truth exists only in simulation: the robot (and its twin) "
                        "have no true pose; choose odometry, gm or agm")
    injections = [inject.parse(s) for s in (args.inject or [])]
    for inj in injections:
        inject.require_implemented(inj)          # before the boot: a clear error at once
    cfg, _ = check_run_args(args)
    ref0 = np.asarray(cfg.trajectory(args.scenario).start, float)
    ps = params.load(cfg.path, controller=args.controller, feedback=args.feedback,
                trajectory=args.scenario)
    app = TwinApp(ps, pose0=ref0, board=_board(args), config=args.config)
    if injections:
        inject.Injector(app, injections, dt_s=cfg.imu_dt_s)
    return cfg, app, injections


def finish_closed_loop(args: TwinOptions, cfg, app, injections):
    """closed_loop's run and measurement, from prepare_closed_loop's set-up."""
    from host.sim import metrics
    from host.sim import runner
    from host.twin import inject

    res = runner.simulate(cfg, args.scenario, args.controller, args.feedback, seed=args.seed, app=app,
                     duration_s=args.seconds)
    res.engine = "twin"
    m = metrics.compute(res)
    if injections:
        m["injections"] = inject.report(res, injections, app.reset_ks)
    return m, res, app


def serve(board, port: int, seconds, live=None) -> int:
    """Real-time twin with a robot standing on the floor; HC-06 side on a TCP socket. ``live``
    (host.tools.foxglove_live.LiveView): every byte the firmware sends also goes to it, with or
    without a host connected."""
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
    tap = live.tap() if live is not None else None
    if tap is not None:                 # the view sees the firmware's stream from the start
        board.hc06.connected = True
        board.hc06.sink = tap
    x = y = phi = 0.0
    wheel_ang = [0.0, 0.0]
    raw = board._raw_toml()
    rob = raw["robot"]
    r_m, b_m = float(rob["wheel_radius_m"]), float(rob["wheel_base_m"])
    cpr = float(rob["encoder_ppr"]) * float(rob["encoder_quadrature"])
    g, bh, bz = 9.80665, 20.0, -40.0
    dt = 0.02
    # a live sensor's noise ([sim] figures): a bit-constant sample is a stuck sensor to the
    # image's health monitor (firmware/core/src/health.c)
    sim = raw.get("sim", {})
    std = np.array([float(sim.get("gyro", {}).get("noise_std_rad_s", 0.0025))] * 3
                   + [float(sim.get("accel", {}).get("noise_std_m_s2", 0.05))] * 3 + [0.5] * 3)
    rng = np.random.default_rng(int(sim.get("seed", 1)))
    t_wall0, t_sim0 = time.monotonic(), board.m.now_s()
    try:
        while seconds is None or board.m.now_s() - t_sim0 < seconds:
            if conn is None:
                try:
                    conn, _ = srv.accept()
                    conn.setblocking(False)
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    board.hc06.connected = True
                    board.hc06.sink = ((lambda d: conn.sendall(d)) if tap is None else
                                       (lambda d: (conn.sendall(d), tap(d))))
                except BlockingIOError:
                    pass
            if conn is not None:
                try:
                    data = conn.recv(4096)
                    if data == b"":
                        conn.close()
                        conn = None
                        board.hc06.connected = tap is not None
                        board.hc06.sink = tap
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
            imu += rng.normal(0.0, 1.0, 9) * std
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
