"""The emulated Cortex-M4F of the board twin: unicorn runs the Thumb-2 and FPU instructions of the
unchanged image; this module adds what unicorn does not have: the memory map of the part, MMIO
dispatch to the peripheral models, a time base, and exception entry/return (the NVIC's job).

Time: one executed instruction is one core clock (the twin counts instructions, it does not model
flash wait states or pipeline stalls), so simulated time = (instructions + skipped cycles) / core
clock. Skipped cycles come from polling loops: when the image re-reads the same status register
with no register write in between, nothing can change until the next peripheral event, so the
twin jumps ahead (at most POLL_SKIP_US at a time) instead of executing the idle iterations. A
poll is a loop: the same code (translation block) reading the same register again, in one context
(an exception entry or return or a WFI in between makes the next read a fresh one). Skipping
anywhere else jumps time over code that is not idle: the UART3 ISR's two reads of C2 (TIE off
when its transmit ring is empty) jumped a byte time while UART4's received byte waited for that
ISR, and UART4's next byte overran it - a lost START no chip would have. With
``skip_polls=False`` every iteration runs (exact instruction counts for the bench).

Exceptions (ARMv7-M ARM B1.5.6 "Exception entry behavior", B1.5.8 "Exception return behavior"):
the twin stacks the extended 26-word frame (R0-R3, R12, LR, PC, xPSR, S0-S15, FPSCR, reserved)
on every entry - the image's main loop uses the FPU, so with FPCCR.ASPEN/LSPEN at their reset
value of 1 the chip reserves the same space (lazy stacking is not modelled: the registers are
always saved) - sets LR to EXC_RETURN 0xFFFFFFE9 (thread mode, MSP, FP frame) and jumps to the
vector. A branch to 0xFFFFFFxx is caught as the exception return and unstacks the frame. Nesting
follows the NVIC priorities (lower value first, IPR high nibble only: K64 has 4 priority bits,
K64 RM 3.2.2.1); PRIMASK (CPSID/CPSIE) masks all configurable interrupts.
"""
from __future__ import annotations

import ctypes
import math
import struct
from dataclasses import dataclass, field

from unicorn import (UC_ARCH_ARM, UC_HOOK_BLOCK, UC_HOOK_CODE, UC_HOOK_MEM_INVALID,
                     UC_MODE_MCLASS, UC_MODE_THUMB, Uc, UcError)
from unicorn import arm_const

FLASH = (0x00000000, 0x00100000)       # program flash 1 MB (K64 RM 4.2 system memory map)
SRAM_L = (0x1FFF0000, 0x00010000)      # SRAM_L 64 KB
SRAM_U = (0x20000000, 0x00030000)      # SRAM_U 192 KB
PERIPH = (0x40000000, 0x00100000)      # AIPS0/AIPS1 peripheral slots (4 KB each) + GPIO
SCS = (0xE000E000, 0x00001000)         # System Control Space: SysTick, NVIC, SCB
EXC_PAGE = 0xFFFFF000                  # EXC_RETURN values land here
POLL_SKIP_US = 100.0
POLL_WINDOW = 64                       # instructions between two reads for it to be a poll


_FRAME_REGS = [arm_const.UC_ARM_REG_R0, arm_const.UC_ARM_REG_R1, arm_const.UC_ARM_REG_R2, arm_const.UC_ARM_REG_R3,
               arm_const.UC_ARM_REG_R12, arm_const.UC_ARM_REG_LR, arm_const.UC_ARM_REG_XPSR] + \
    [getattr(arm_const, f"UC_ARM_REG_S{i}") for i in range(16)] + [arm_const.UC_ARM_REG_FPSCR]
# EPSR.IT: ICI/IT[1:0] in xPSR[26:25], IT[7:2] in xPSR[15:10] (ARMv7-M ARM B1.4.2). An interrupt
# can be taken inside an IT block: unicorn ends a translation block inside one (at a page end,
# for one) and the twin then stops at that block's start. unicorn exposes the IT state in
# UC_ARM_REG_XPSR (read and write; checked by test_twin's IT-block test), so the twin stacks it
# with the frame and restores it on return as the chip does (B1.5.6, B1.5.8), rather than
# holding interrupts back until the block ends.
_IT_MASK = 0x0600FC00
_RET_REGS = [arm_const.UC_ARM_REG_R0, arm_const.UC_ARM_REG_R1, arm_const.UC_ARM_REG_R2, arm_const.UC_ARM_REG_R3,
             arm_const.UC_ARM_REG_R12, arm_const.UC_ARM_REG_LR] + \
    [getattr(arm_const, f"UC_ARM_REG_S{i}") for i in range(16)] + [arm_const.UC_ARM_REG_FPSCR, arm_const.UC_ARM_REG_SP]


class TwinFault(Exception):
    """The image did something the chip would refuse (ungated access, illegal clock...)."""


class McuReset(TwinFault):
    """The MCU reset while the caller waited for a tick (a WDOG time-out): the image boots
    again from its reset vector; ``t_s``, ``cause`` (RCM name, e.g. "WDOG") and ``why``."""

    def __init__(self, t_s: float, cause: str, why: str):
        super().__init__(f"MCU reset at {t_s:.3f} s: {cause} ({why})")
        self.t_s, self.cause, self.why = t_s, cause, why


def _raw(uc):
    """(the binding's ctypes library, the engine handle), or None where the binding's internals
    are not the ones the fast paths below were written against (they then use its public calls)."""
    try:
        from unicorn.unicorn_py3.unicorn import uclib
        return uclib, uc._uch
    except (ImportError, AttributeError):
        return None


def _reg_reader(uc):
    """uc.reg_read for 32-bit core registers without the binding's per-call register-class
    dispatch (a twin run reads PC and PRIMASK some 100,000 times a simulated second)."""
    raw = _raw(uc)
    if raw is None:
        return uc.reg_read
    fn, handle = raw[0].uc_reg_read, raw[1]
    buf = ctypes.c_uint32()
    ref = ctypes.byref(buf)

    def read(reg_id: int) -> int:
        if fn(handle, reg_id, ref) != 0:
            return uc.reg_read(reg_id)              # the binding raises the error
        return buf.value
    return read


def _batch_access(uc, regs):
    """(read() -> list, write(values)) of these 32-bit registers in one call each, the buffers
    made once (exception entry and return move 24 registers)."""
    raw = _raw(uc)
    if raw is None:
        return (lambda: list(uc.reg_read_batch(regs)),
                lambda values: uc.reg_write_batch(list(zip(regs, values))))
    lib, handle = raw
    n = len(regs)
    ids = (ctypes.c_int * n)(*regs)
    vals = (ctypes.c_uint32 * n)()
    ptrs = (ctypes.c_void_p * n)(*[ctypes.addressof(vals) + 4 * i for i in range(n)])

    def read() -> list:
        status = lib.uc_reg_read_batch(handle, ids, ptrs, n)
        if status != 0:
            raise UcError(status)
        return list(vals)

    def write(values) -> None:
        vals[:] = [v & 0xFFFFFFFF for v in values]
        status = lib.uc_reg_write_batch(handle, ids, ptrs, n)
        if status != 0:
            raise UcError(status)
    return read, write


def _add_block_hook(uc, on_block) -> None:
    """UC_HOOK_BLOCK calling on_block(address, size) straight from the C callback: the
    binding's two Python wrapper frames per block were a fifth of a twin run. An exception in
    the hook stops the emulation and is raised by emu_start, as the binding's own hooks do."""
    raw = _raw(uc)
    try:
        from unicorn.unicorn_py3.unicorn import HOOK_CODE_CFUNC
        from unicorn.unicorn_py3.arch.types import uc_hook_h
        callbacks = uc._callbacks
    except (ImportError, AttributeError):
        raw = None
    if raw is None:
        uc.hook_add(UC_HOOK_BLOCK, lambda _uc, address, size, _data: on_block(address, size))
        return
    lib, handle = raw

    def cb(_handle, address, size, _key):
        try:
            on_block(address, size)
        except BaseException as exc:                # noqa: BLE001 - re-raised by emu_start
            if uc._hook_exception is None:
                uc._hook_exception = exc
            uc.emu_stop()

    fptr = HOOK_CODE_CFUNC(cb)
    h = uc_hook_h()
    status = lib.uc_hook_add(handle, ctypes.byref(h), UC_HOOK_BLOCK, fptr, ctypes.c_void_p(0),
                             ctypes.c_uint64(1), ctypes.c_uint64(0))
    if status != 0:
        raise UcError(status)
    callbacks[h.value] = fptr                       # the binding keeps hooks alive this way


@dataclass
class Stats:
    instructions: int = 0
    skipped_cycles: int = 0
    exceptions: int = 0
    wfi: int = 0
    by_irq: dict = field(default_factory=dict)


class Machine:
    def __init__(self, elf_path, *, skip_polls: bool = True, strict: bool = True):
        from elftools.elf.elffile import ELFFile

        self.skip_polls = skip_polls
        self.strict = strict
        self.violations: list[str] = []
        self.uc = uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(arm_const.UC_CPU_ARM_CORTEX_M4)
        for base, size in (FLASH, SRAM_L, SRAM_U):
            uc.mem_map(base, size)
        uc.mem_map(EXC_PAGE, 0x1000)
        uc.mem_write(EXC_PAGE, b"\x00\xbf" * 0x800)          # NOPs: fetched only to be caught
        with open(elf_path, "rb") as fh:
            elf = ELFFile(fh)
            for seg in elf.iter_segments():
                if seg["p_type"] == "PT_LOAD" and seg["p_filesz"]:
                    uc.mem_write(seg["p_paddr"], seg.data())
            self.symbols = {}
            symtab = elf.get_section_by_name(".symtab")
            for s in symtab.iter_symbols():
                if s.name and s["st_info"]["type"] in ("STT_FUNC", "STT_OBJECT", "STT_NOTYPE"):
                    self.symbols.setdefault(s.name, (s["st_value"], s["st_size"]))
            self.elf_path = str(elf_path)
        self.pages: dict[int, object] = {}        # 4 KB page -> peripheral model
        self.periphs: list = []
        self.core_hz = 20971520.0                 # the model of the MCG/SIM updates these
        self.bus_hz = 20971520.0
        self.cycles_skipped = 0
        self.icount = 0
        self.stop_at = 0
        self.stats = Stats()
        self._ninstr: dict[tuple[int, int], int] = {}
        self._last_read: dict[tuple[int, int], tuple[int, int]] = {}
        self._stop_reason = None
        self.exc_stack: list[int] = []            # active exception numbers, innermost last
        self.nvic = None                          # set by the NVIC model
        self.wfi_addrs = self._find_wfi()
        uc.mmio_map(PERIPH[0], PERIPH[1], self._mmio_read, PERIPH[0], self._mmio_write, PERIPH[0])
        uc.mmio_map(SCS[0], SCS[1], self._mmio_read, SCS[0], self._mmio_write, SCS[0])
        self._reg = _reg_reader(uc)
        self._read_frame, _ = _batch_access(uc, _FRAME_REGS)
        _, self._write_ret = _batch_access(uc, _RET_REGS)
        _add_block_hook(uc, self._on_block)
        uc.hook_add(UC_HOOK_CODE, self._on_excret, begin=EXC_PAGE, end=EXC_PAGE + 0xFFF)
        for a in self.wfi_addrs:
            uc.hook_add(UC_HOOK_CODE, self._on_wfi, begin=a, end=a)
        uc.hook_add(UC_HOOK_MEM_INVALID, self._on_invalid)
        self.halted = False
        self.resets: list[tuple[float, str, str]] = []   # (time s, cause, why) of each reset
        self.reset_hook = None        # callable(cause): the board rebuilds its on-chip models
        self._pending_reset = None
        self._redirect = None         # (pc) to continue at: fault injection (loop-hang)
        self._cpu_reset()

    def _cpu_reset(self) -> None:
        """The core's reset (ARMv7-M B1.5.5): SP and PC from the vector table, thread mode,
        PRIMASK/CONTROL/FPSCR clear, no active exception. RAM keeps its contents."""
        uc = self.uc
        sp, pc = struct.unpack("<II", bytes(uc.mem_read(0, 8)))
        uc.reg_write(arm_const.UC_ARM_REG_PRIMASK, 0)
        uc.reg_write(arm_const.UC_ARM_REG_CONTROL, 0)
        uc.reg_write(arm_const.UC_ARM_REG_FPSCR, 0)
        uc.reg_write(arm_const.UC_ARM_REG_MSP, sp)
        uc.reg_write(arm_const.UC_ARM_REG_SP, sp)
        uc.reg_write(arm_const.UC_ARM_REG_LR, 0xFFFFFFFF)
        self.pc = pc
        self.exc_stack = []
        self._frames = []

    def request_reset(self, cause: str, why: str = "") -> None:
        """A reset source fired (the WDOG's time-out): the chip resets at the next stop of the
        emulation (at once when called from outside it)."""
        if self._pending_reset is None:
            self._pending_reset = (cause, why)
        if self._in_emu:
            self.uc.emu_stop()

    def _do_reset(self) -> None:
        cause, why = self._pending_reset
        self._pending_reset = None
        self.resets.append((self.now_s(), cause, why))
        self._cpu_reset()
        self._last_read.clear()
        self.stop_at = 0
        if self.reset_hook is not None:
            self.reset_hook(cause)
        self.set_core_hz(20971520.0, 20971520.0)      # FEI at reset (hardware-notes 2)

    def redirect(self, pc: int) -> None:
        """Continue at pc (a code hook's fault injection): the emulation stops and resumes there."""
        self._redirect = pc
        self.uc.emu_stop()

    # -- image helpers ----------------------------------------------------------------------
    def _find_wfi(self) -> list[int]:
        """Addresses of the WFI instructions in the functions main and Reset_Handler."""
        out = []
        for name in ("main", "Reset_Handler"):
            if name not in self.symbols:
                continue
            addr, size = self.symbols[name]
            addr &= ~1
            code = bytes(self.uc.mem_read(addr, size))
            i = 0
            while i + 1 < len(code):
                hw = code[i] | (code[i + 1] << 8)
                if hw == 0xBF30:
                    out.append(addr + i)
                i += 4 if (hw >> 11) in (0x1D, 0x1E, 0x1F) else 2
        return out

    def sym(self, name: str) -> int:
        return self.symbols[name][0]

    def read(self, addr: int, n: int) -> bytes:
        return bytes(self.uc.mem_read(addr, n))

    def read_u32(self, addr: int) -> int:
        return struct.unpack("<I", self.read(addr, 4))[0]

    # -- peripherals ------------------------------------------------------------------------
    def attach(self, periph) -> None:
        for page in range(periph.base & ~0xFFF, periph.base + periph.size, 0x1000):
            self.pages[page] = periph
        self.periphs.append(periph)
        periph.machine = self

    def violation(self, text: str) -> None:
        self.violations.append(f"t={self.now_s() * 1e3:.3f} ms: {text}")
        if self.strict:
            if self._in_emu:
                # raising inside a unicorn callback would be swallowed: stop, raise after
                self._pending_fault = text
                self.uc.emu_stop()
            else:
                raise TwinFault(text)

    _in_emu = False
    _pending_fault = None

    def _dispatch(self, addr: int):
        p = self.pages.get(addr & ~0xFFF)
        if p is None:
            self.violation(f"access to 0x{addr:08X}: no peripheral modelled there (a bus fault "
                           "on the chip if nothing is mapped)")
            return None
        if not p.clock_on():
            self.violation(f"access to {p.name} at 0x{addr:08X} with its clock gate off "
                           f"({p.gate_text}): a bus fault on the chip (RM 12.2.8-12.2.13)")
            return None
        return p

    def _mmio_read(self, uc, off, size, base):
        addr = base + off
        p = self._dispatch(addr)
        if p is None:
            return 0
        if self.skip_polls:
            # the same register read again by the same code, re-entered (unicorn's PC in a
            # memory callback is the start of the running translation block): a
            # read-modify-write of C2 in a UART ISR reads one register twice, and is no poll
            key = (addr, self._reg(arm_const.UC_ARM_REG_PC))
            last = self._last_read.get(key)
            if last is not None and self.icount - last[0] < POLL_WINDOW and \
                    self._nblocks != last[1]:       # that block ran again: a loop
                self._skip_idle(getattr(p, "time_source", False))
            self._last_read[key] = (self.icount, self._nblocks)
        return p.read(addr - p.base, size) & ((1 << (8 * size)) - 1)

    def _mmio_write(self, uc, off, size, value, base):
        addr = base + off
        p = self._dispatch(addr)
        if p is None:
            return
        self._last_read.clear()
        p.write(addr - p.base, size, value)

    def wake(self, t_s: float | None = None) -> None:
        """A model has a new event at t_s (None: an interrupt may be due now): stop there."""
        c = 0 if t_s is None else self.s_to_cycles(t_s)
        if c < self.stop_at:
            self.stop_at = c

    def _skip_idle(self, time_source: bool) -> None:
        """A polling re-read: jump to the next event instead of spinning. Re-reading a timer
        (a time-bounded wait) jumps at most POLL_SKIP_US; re-reading a status register jumps
        only when an event is due within POLL_SKIP_US (a loop bounded by an iteration count
        must run its iterations)."""
        now = self.now()
        nxt = self.next_event()
        cap = now + int(POLL_SKIP_US * 1e-6 * self.core_hz)
        if time_source:
            target = cap if nxt is None else min(nxt, cap)
        elif nxt is not None and nxt <= cap:
            target = nxt
        else:
            return
        if target > now:
            self.cycles_skipped += target - now
            self.stats.skipped_cycles += target - now
            self._run_events()
            if self.nvic is not None and self.nvic.any_pending_enabled():
                self.stop_at = 0            # an interrupt may be due: look at it now

    # -- time -------------------------------------------------------------------------------
    def now(self) -> int:
        """Core clock cycles since reset."""
        return self.icount + self.cycles_skipped

    def now_s(self) -> float:
        return self.time_base_s + (self.now() - self.time_base_cycles) / self.core_hz

    time_base_s = 0.0
    time_base_cycles = 0

    def set_core_hz(self, hz: float, bus_hz: float) -> None:
        """The MCG/SIM models call this when the clock tree changes."""
        t = self.now_s()
        self.time_base_s = t
        self.time_base_cycles = self.now()
        self.core_hz = float(hz)
        self.bus_hz = float(bus_hz)
        for p in self.periphs:
            p.clock_changed()

    def s_to_cycles(self, s: float) -> int:
        return self.time_base_cycles + int(math.ceil((s - self.time_base_s) * self.core_hz - 1e-6))

    def _timed(self) -> list:
        """The models that have events of their own (override next_event_s)."""
        from .periph.base import Periph
        n = len(self.periphs)
        if self._timed_n != n:
            self._timed_cache = [p for p in self.periphs
                                 if type(p).next_event_s is not Periph.next_event_s or
                                 type(p).advance is not Periph.advance]
            self._timed_n = n
        return self._timed_cache

    _timed_n = -1
    _timed_cache: list = []

    def next_event(self):
        best = None
        for p in self._timed():
            t = p.next_event_s()
            if t is not None and (best is None or t < best):
                best = t
        return None if best is None else self.s_to_cycles(best)

    def _run_events(self) -> None:
        t = self.now_s()
        for p in self._timed():
            p.advance(t)

    # -- hooks ------------------------------------------------------------------------------
    def _count(self, address: int, size: int) -> int:
        key = (address, size)
        n = self._ninstr.get(key)
        if n is None:
            code = bytes(self.uc.mem_read(address, size))
            n, i = 0, 0
            while i + 1 < len(code):
                hw = code[i] | (code[i + 1] << 8)
                i += 4 if (hw >> 11) in (0x1D, 0x1E, 0x1F) else 2
                n += 1
            self._ninstr[key] = n
        return n

    _nblocks = 0                                # translation blocks entered (poll detection)

    def _on_block(self, address, size):
        self._nblocks += 1
        n = self._ninstr.get((address, size))
        self.icount += self._count(address, size) if n is None else n
        if self.icount + self.cycles_skipped >= self.stop_at:
            self.uc.emu_stop()

    def _on_wfi(self, uc, address, size, data):
        self._stop_reason = ("wfi", address)
        uc.emu_stop()

    def _on_excret(self, uc, address, size, data):
        self._stop_reason = ("excret", address | 1)
        uc.emu_stop()

    def _on_invalid(self, uc, access, address, size, value, data):
        self._stop_reason = ("fault", address)
        return False

    # -- exceptions -------------------------------------------------------------------------
    def current_priority(self) -> int:
        if not self.exc_stack:
            return 256
        return min(self.nvic.exc_priority(e) for e in self.exc_stack)

    def _primask(self) -> int:
        return self._reg(arm_const.UC_ARM_REG_PRIMASK) & 1

    def _enter(self, exc: int) -> None:
        uc = self.uc
        sp = self._reg(arm_const.UC_ARM_REG_SP)
        frame_words = 26
        align = (sp - 4 * frame_words) & 4       # 8-byte stack alignment (CCR.STKALIGN = 1)
        sp_new = (sp - 4 * frame_words) & ~7
        vals = self._read_frame()
        regs = list(vals[0:6])
        xpsr = vals[6]                            # APSR flags and EPSR.IT (see _IT_MASK)
        if align or (sp & 4):
            xpsr |= 1 << 9
        else:
            xpsr &= ~(1 << 9)
        fregs = list(vals[7:23])
        fpscr = vals[23]
        words = regs + [self.pc & ~1, xpsr | (1 << 24)] + fregs + [fpscr, 0]
        uc.mem_write(sp_new, struct.pack("<26I", *[w & 0xFFFFFFFF for w in words]))
        self._frames = getattr(self, "_frames", [])
        self._frames.append((sp, sp_new))
        uc.reg_write(arm_const.UC_ARM_REG_SP, sp_new)
        uc.reg_write(arm_const.UC_ARM_REG_LR, 0xFFFFFFE9)
        # the handler starts outside any IT block (B1.5.6: ITSTATE = 0); left set, unicorn
        # would run the handler's first instructions under the interrupted block's condition
        uc.reg_write(arm_const.UC_ARM_REG_XPSR, vals[6] & ~_IT_MASK)
        self.exc_stack.append(exc)
        self._last_read.clear()                  # a poll is a loop in one context (_mmio_read)
        vec = self.read_u32(4 * exc)
        self.pc = vec
        self.stats.exceptions += 1
        self.stats.by_irq[exc - 16] = self.stats.by_irq.get(exc - 16, 0) + 1
        self.nvic.activate(exc)
        self.icount += 12                          # exception entry latency (12 cycles)

    def _return(self) -> None:
        uc = self.uc
        if not self.exc_stack:
            self.violation("exception return with no active exception")
            return
        exc = self.exc_stack.pop()
        self.nvic.deactivate(exc)
        self._last_read.clear()
        sp_old, sp_frame = self._frames.pop()
        w = struct.unpack("<26I", self.read(sp_frame, 104))
        self._write_ret(list(w[0:6]) + list(w[8:24]) + [w[24], sp_old])
        xpsr = w[7]
        # flags and the IT state of an interrupted IT block come back (B1.5.8); IPSR keeps
        # the value in unicorn's register (the twin tracks the active exceptions in exc_stack
        # and catches EXC_RETURN itself; it never sets IPSR in unicorn)
        ipsr = self._reg(arm_const.UC_ARM_REG_XPSR) & 0x1FF
        uc.reg_write(arm_const.UC_ARM_REG_XPSR, (xpsr & (0xF80F0000 | _IT_MASK)) | (1 << 24) | ipsr)
        self.pc = w[6] | 1
        self.icount += 10

    def _take_interrupt(self) -> bool:
        """Enter the highest-priority pending, enabled exception that may preempt."""
        if self.nvic is None:
            return False
        exc = self.nvic.pending_exception(self.current_priority(), self._primask())
        if exc is None:
            return False
        self._enter(exc)
        return True

    # -- running ----------------------------------------------------------------------------
    def _sleep(self, end: int, predicate) -> None:
        """WFI: sleep (the Kinetis Wait mode: SLEEPDEEP = 0) until an interrupt is pending (WFI
        wakes even with PRIMASK set), the end of the run or the caller's predicate. The models
        that behave differently in Wait mode are told when it begins and ends (sleep_changed)."""
        asleep = False
        while not self.nvic.any_pending_enabled():
            if not asleep:
                asleep = True
                for p in self._timed():
                    p.sleep_changed(True)
            nxt = self.next_event()
            if nxt is None or nxt >= end:
                self.cycles_skipped += max(0, end - self.now())
                self._run_events()
                break
            self.cycles_skipped += max(1, nxt - self.now())
            self._run_events()
            if predicate() or self._pending_reset is not None:
                break
        if asleep:
            for p in self._timed():
                p.sleep_changed(False)

    def run_for(self, seconds: float) -> None:
        self.run_until(lambda: False, self.now_s() + seconds)

    def run_until(self, predicate, t_end_s: float) -> bool:
        """Runs until predicate() is true (checked after every stop) or t_end_s. Returns
        whether the predicate became true."""
        uc = self.uc
        while True:
            if self._pending_reset is not None:
                self._do_reset()
            if predicate():
                return True
            end = self.s_to_cycles(t_end_s)
            now = self.now()
            if now >= end:
                return False
            self._run_events()
            if self._pending_reset is not None:
                continue
            while self._take_interrupt():
                pass
            nxt = self.next_event()
            stop = end if nxt is None else min(nxt, end)
            if self.nvic is not None and self._primask() and \
                    self.nvic.pending_exception(self.current_priority(), 0) is not None:
                stop = min(stop, now + 64)       # masked by PRIMASK: look again soon
            self.stop_at = max(stop, now + 1)
            self._stop_reason = None
            try:
                self._in_emu = True
                uc.emu_start(self.pc | 1, 0xFFFFFFFF)
            except UcError as exc:
                pc = uc.reg_read(arm_const.UC_ARM_REG_PC)
                if pc >= 0xFFFFFF00:
                    self._stop_reason = ("excret", pc)
                elif self._stop_reason and self._stop_reason[0] == "excret":
                    pass
                else:
                    raise TwinFault(f"CPU fault at pc=0x{pc:08X}: {exc} "
                                    f"({self._stop_reason})") from None
            finally:
                self._in_emu = False
                self.stats.instructions = self.icount
            if self._pending_fault is not None:
                text, self._pending_fault = self._pending_fault, None
                raise TwinFault(text)
            self.pc = self._reg(arm_const.UC_ARM_REG_PC)
            if self._redirect is not None:
                self.pc, self._redirect = self._redirect, None
                continue
            if self._pending_reset is not None:
                continue
            reason = self._stop_reason
            if reason is None:
                continue
            if reason[0] == "excret":
                self._return()
            elif reason[0] == "wfi":
                self.stats.wfi += 1
                self._last_read.clear()
                self.pc = reason[1] + 2
                self._sleep(end, predicate)
            elif reason[0] == "fault":
                raise TwinFault(f"invalid memory access at 0x{reason[1]:08X} "
                                f"(pc=0x{self.pc:08X})")
