"""One twin run forked at an injection into one run per fault kind (tests/test_fault_injection.py).

Until the injection every kind's run is the same: the same image, scenario, seed and samples.
``fan_out`` runs that part once; at the injection's sample it forks one child per further kind,
each of which takes its own kind and runs on to the end, so the boot and the healthy first
seconds are emulated once, not once per kind. Each process measures its run as
host.tools.twin.closed_loop does (finish_closed_loop) and the children send theirs back
pickled. POSIX only (os.fork); unicorn keeps the emulated chip in the process's private memory,
so each child runs its own copy.
"""
from __future__ import annotations

import os
import pickle
import select
import time
import traceback
from dataclasses import dataclass


@dataclass
class Run:
    """What the tests read of one kind's run."""
    metrics: dict            # host.sim.metrics.compute, with "injections"
    rec: object              # the records (host.core.app.OUTPUT_DTYPE)
    imu_dt_s: float


def _result(args, cfg, app, injections) -> Run:
    from host.tools.twin import finish_closed_loop

    m, res, _ = finish_closed_loop(args, cfg, app, injections)
    return Run(m, res.rec, float(res.cfg.imu_dt_s))


def fan_out(args, kinds, t_inject_s: float, timeout_s: float = 600.0) -> dict:
    """{kind: Run} of `twin` runs of ``args`` (host.tools.twin.TwinOptions, without inject), each
    with ``KIND@t_inject_s``, from one boot."""
    from host.tools.twin import prepare_closed_loop

    kinds = list(kinds)
    args.inject = [f"{kinds[0]}@{t_inject_s}"]
    cfg, app, injections = prepare_closed_loop(args)
    (inj,) = injections
    children: dict[str, tuple[int, int]] = {}           # kind: (pid, read end of its pipe)
    forked, child = [], {}                              # child: its kind and pipe, in a child

    def fork_here(k: int) -> None:
        # the Injector's own rule, one hook earlier: forked before it applies
        if forked or not inj.due(k, cfg.imu_dt_s):
            return
        forked.append(k)
        for kind in kinds[1:]:
            r, w = os.pipe()
            pid = os.fork()
            if pid == 0:            # the child: this kind, on through the same run to its end
                os.close(r)
                for _, other in children.values():
                    os.close(other)
                children.clear()
                child.update(kind=kind, w=w)
                inj.kind = kind
                return
            os.close(w)
            children[kind] = (pid, r)

    app.pre_tick.insert(0, fork_here)
    ok = False
    try:
        try:
            run = _result(args, cfg, app, injections)
        except BaseException:                           # noqa: BLE001 - reported to the parent
            if child:
                _send(child["w"], ("error", traceback.format_exc()), 1)
            raise
        if child:
            _send(child["w"], ("ok", run), 0)           # never back into pytest
        out = {kinds[0]: run}
        out.update(_collect(children, timeout_s))
        ok = True
    finally:
        for pid, r in children.values():
            _reap(pid, kill=not ok)
            os.close(r)
    if not forked:
        raise RuntimeError(f"the run never reached the injection at {t_inject_s} s: no fork")
    return out


def _send(w: int, message: tuple, status: int) -> None:
    """A child's last act: its result down the pipe, then exit without unwinding."""
    try:
        with os.fdopen(w, "wb") as fh:
            fh.write(pickle.dumps(message))
    finally:
        os._exit(status)


def _collect(children: dict, timeout_s: float) -> dict:
    """Every child's Run, read from its pipe (RuntimeError with its traceback on a failure)."""
    out, bufs = {}, {kind: bytearray() for kind in children}
    fds = {r: kind for kind, (_, r) in children.items()}
    deadline = time.monotonic() + timeout_s
    while fds:
        left = deadline - time.monotonic()
        if left <= 0:
            raise RuntimeError(f"fork children {sorted(fds.values())} did not finish in "
                               f"{timeout_s:g} s")
        ready, _, _ = select.select(list(fds), [], [], left)
        for r in ready:
            chunk = os.read(r, 1 << 20)
            if chunk:
                bufs[fds[r]] += chunk
                continue
            kind = fds.pop(r)                           # closed by fan_out
            if not bufs[kind]:
                raise RuntimeError(f"the {kind} child died without a result")
            status, value = pickle.loads(bytes(bufs[kind]))
            if status != "ok":
                raise RuntimeError(f"the {kind} child failed:\n{value}")
            out[kind] = value
    return out


def _reap(pid: int, kill: bool) -> None:
    try:
        if kill:
            os.kill(pid, 9)
        os.waitpid(pid, 0)
    except (ChildProcessError, ProcessLookupError):
        pass
