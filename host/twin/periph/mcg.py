"""MCG and OSC (RM chapter 25 Multipurpose Clock Generator, chapter 26 Oscillator).

The status register MCG_S follows the programmed mode only through the legal transitions of the
MCG mode state diagram (RM 25.4.1.1, "MCG modes of operation" figure): FEI <-> FBE <-> PBE <->
PEE (plus FEI <-> FEE / FBI, BLPI/BLPE not used). A write that asks for a mode not adjacent to
the current one is refused (recorded as a violation; the status bits stay where they are).

Facts used (RM 25.3 memory map and register descriptions):
- C1 (0x0): CLKS[7:6] 00 FLL/PLL, 01 internal ref, 10 external ref; FRDIV[5:3]; IREFS[2];
  reset 0x04. C2 (0x1): LOCRE0[7], RANGE0[5:4], HGO0[3], EREFS0[2], LP[1], IRCS[0]; reset 0x80.
  C4 (0x3): DMX32[7], DRST_DRS[6:5] (FLL factor 640/1280/1920/2560 with DMX32 = 0).
  C5 (0x4): PRDIV0[4:0] (divide by PRDIV0 + 1; PLL reference 2-4 MHz). C6 (0x5): PLLS[6],
  VDIV0[4:0] (multiply by VDIV0 + 24). S (0x6): LOCK0[6], PLLST[5], IREFST[4], CLKST[3:2],
  OSCINIT0[1]; reset 0x10. C7 (0xC): OSCSEL[1:0].
- FRDIV divides the external reference by 1..128 with RANGE0 = 0, and by 32, 64, 128, 256, 512,
  1024, 1280, 1536 for FRDIV 0..7 with RANGE0 != 0 (RM 25.3.1); the FLL reference must be within
  31.25-39.0625 kHz whenever the FLL runs from it (RM 25.5.3.1, example FEI -> PEE).
- ERR007993 (Kinetis K64 errata): when the FLL reference changes from external to internal,
  C4[DRST_DRS] (or DMX32) must be changed before and restored after the switch, else the FLL
  may end at the wrong frequency. The twin checks that the image toggles DRST_DRS around it.
- PLL lock: LOCK0 sets about tpll_lock = 150 us + 1075 / f_pll_ref after PLLST (data sheet, PLL
  specifications), modelled as that time.

What it does not model: loss-of-clock/lock interrupts and resets, the FLL's trim, low-power
modes, OSC crystal start-up (the FRDM-K64F feeds EXTAL0 with the PHY's 50 MHz clock, EREFS0 = 0).
"""
from __future__ import annotations

from .base import Periph

IRC_SLOW_HZ = 32768.0
IRC_FAST_HZ = 4e6
SWITCH_S = 5e-6             # a reference or clock mux switch: a few cycles of the slower clock
FRDIV_HIGH = (32, 64, 128, 256, 512, 1024, 1280, 1536)
LEGAL = {
    "FEI": {"FEE", "FBI", "FBE"}, "FEE": {"FEI", "FBI", "FBE"}, "FBI": {"FEI", "FEE", "FBE"},
    "FBE": {"FEI", "FEE", "FBI", "PBE"}, "PBE": {"FBE", "PEE"}, "PEE": {"PBE"},
}


class Osc(Periph):
    """OSC_CR (RM 26.71.1, reset 0x00): ERCLKEN[7], EREFSTEN[5], SCxP capacitor bits."""
    name = "OSC"

    def __init__(self):
        super().__init__(0x40065000)
        self.cr = 0x00

    def read(self, off, size):
        return self.cr if off == 0 else 0

    def write(self, off, size, value):
        if off == 0:
            self.cr = value & 0xFF


class Mcg(Periph):
    name = "MCG"

    def __init__(self, ext_ref_hz: float | None = 50e6, pll_locks: bool = True):
        super().__init__(0x40064000)
        self.ext_ref_hz = ext_ref_hz       # None: no clock on EXTAL0 (PHY not running)
        self.pll_locks = pll_locks         # False: fault injection, LOCK0 never sets
        self.r = {0x0: 0x04, 0x1: 0x80, 0x2: 0x00, 0x3: 0x00, 0x4: 0x00, 0x5: 0x00, 0x6: 0x10,
                  0x8: 0x02, 0xC: 0x00, 0xD: 0x80}
        self.mode = "FEI"
        self.pending = []                   # (time_s, field, value)
        self.sim = None
        self.history = ["FEI"]
        self.drs_at_ext = None              # C4 DRST_DRS when the FLL went on the external ref
        self.errata_ok = True

    # -- derived quantities -------------------------------------------------------------------
    def ext_ok(self) -> bool:
        return self.ext_ref_hz is not None

    def fll_ref_hz(self):
        c1, c2 = self.r[0x0], self.r[0x1]
        if self.r[0x6] & 0x10:
            return IRC_SLOW_HZ
        if not self.ext_ok():
            return None
        frdiv = (c1 >> 3) & 7
        div = FRDIV_HIGH[frdiv] if (c2 >> 4) & 3 else (1 << frdiv)
        return self.ext_ref_hz / div

    def fll_hz(self):
        ref = self.fll_ref_hz()
        if ref is None:
            return None
        drs = (self.r[0x3] >> 5) & 3
        return ref * 640 * (drs + 1)      # DMX32 = 0: 640, 1280, 1920, 2560 (RM 25.3.4)

    def pll_hz(self):
        if not self.ext_ok():
            return None
        return self.ext_ref_hz / ((self.r[0x4] & 0x1F) + 1) * ((self.r[0x5] & 0x1F) + 24)

    def mcgout_hz(self) -> float:
        clkst = (self.r[0x6] >> 2) & 3
        if clkst == 0:
            f = self.fll_hz()
        elif clkst == 1:
            f = IRC_FAST_HZ if self.r[0x1] & 1 else IRC_SLOW_HZ
        elif clkst == 2:
            f = self.ext_ref_hz
        else:
            f = self.pll_hz()
        return f if f is not None else 1.0     # a dead reference: the part barely runs

    @staticmethod
    def mode_of(clks: int, irefs: int, plls: int) -> str | None:
        if clks == 0:
            return ("PEE" if plls else ("FEI" if irefs else "FEE"))
        if clks == 1 and not plls:
            return "FBI"
        if clks == 2:
            return "PBE" if plls else "FBE"
        return None

    def programmed_mode(self):
        c1 = self.r[0x0]
        return self.mode_of(c1 >> 6, (c1 >> 2) & 1, (self.r[0x5] >> 6) & 1)

    # -- registers ----------------------------------------------------------------------------
    def read(self, off, size):
        return self.r.get(off, 0)

    def write(self, off, size, value):
        value &= 0xFF
        if off not in self.r or off == 0x6:
            return
        old = self.r[off]
        if off in (0x0, 0x5):
            c1 = value if off == 0x0 else self.r[0x0]
            c6 = value if off == 0x5 else self.r[0x5]
            want = self.mode_of(c1 >> 6, (c1 >> 2) & 1, (c6 >> 6) & 1)
            if want != self.mode and want not in LEGAL.get(self.mode, ()):
                self.violation(f"illegal mode transition {self.mode} -> {want} (RM 25.4.1.1)")
                return
            if want in ("FBE", "PBE", "FEE") and ((c1 >> 3) & 7) != ((old >> 3) & 7 if off == 0
                                                                        else (c1 >> 3) & 7):
                pass
        if off == 0x0 and ((old >> 2) & 1) == 0 and ((value >> 2) & 1) == 1 \
                and not (self.r[0x6] & 0x10):
            # ERR007993: FLL reference external -> internal
            if self.drs_at_ext is not None and ((self.r[0x3] >> 5) & 3) == self.drs_at_ext:
                self.errata_ok = False
                self.machine.violations.append(
                    "MCG: FLL reference switched external -> internal without changing "
                    "C4[DRST_DRS] first (ERR007993 workaround missing)")
        self.r[off] = value
        if off == 0x3 and ((self.r[0x6] >> 2) & 3) == 0:
            self._status_changed()          # DRST_DRS changes the FLL output at once
        if off == 0x1 and (old & 0x80) and not (value & 0x80):
            self.machine.violations.append(
                "MCG: C2 written whole, LOCRE0 (reset 1) cleared: read-modify-write C2")
        self._schedule()

    def _schedule(self) -> None:
        """Status bits move towards the programmed mode after the switch times."""
        t = self.now_s()
        c1, c6, s = self.r[0x0], self.r[0x5], self.r[0x6]
        self.pending = []
        irefs = (c1 >> 2) & 1
        if irefs != (s >> 4) & 1:
            if irefs or self.ext_ok():          # the mux only switches with a clock on both sides
                self.pending.append((t + SWITCH_S, "IREFST", irefs))
        plls = (c6 >> 6) & 1
        if plls != (s >> 5) & 1 and (not plls or self.ext_ok()):
            self.pending.append((t + SWITCH_S, "PLLST", plls))
        clks = c1 >> 6
        self.pending.append((t + SWITCH_S, "CLKST", clks))
        self.machine.wake(t + SWITCH_S)

    def _apply(self, field: str, v: int, t: float) -> None:
        s = self.r[0x6]
        if field == "IREFST":
            s = (s & ~0x10) | (v << 4)
            if v == 0:
                self.drs_at_ext = (self.r[0x3] >> 5) & 3
            self.r[0x6] = s
            self._schedule_clkst(t)
        elif field == "PLLST":
            s = (s & ~0x20) | (v << 5)
            s &= ~0x40
            self.r[0x6] = s
            if v:
                ref = self.ext_ref_hz / ((self.r[0x4] & 0x1F) + 1)
                vco = self.pll_hz()
                if 2e6 <= ref <= 4e6 and 90e6 <= vco <= 180e6 and self.pll_locks:
                    self.pending.append((t + 150e-6 + 1075.0 / ref, "LOCK0", 1))
                    self.machine.wake(t + 150e-6 + 1075.0 / ref)
                elif self.pll_locks:
                    self.machine.violations.append(
                        f"MCG: PLL reference {ref / 1e6:.3f} MHz / VCO {vco / 1e6:.1f} MHz out "
                        "of range (2-4 MHz, 90-180 MHz): no lock")
            self._schedule_clkst(t)
        elif field == "LOCK0":
            self.r[0x6] = s | 0x40
            self._schedule_clkst(t)
        elif field == "CLKST":
            self._schedule_clkst(t, now=True)

    def _schedule_clkst(self, t: float, now: bool = False) -> None:
        """CLKST: 0 FLL, 1 IRC, 2 external, 3 PLL (PLLST = 1 and locked with CLKS = 00)."""
        c1, s = self.r[0x0], self.r[0x6]
        clks = c1 >> 6
        if clks == 0:
            st = 3 if (s & 0x20) else 0
            if st == 3 and not (s & 0x40):
                return                          # the PLL is not locked: CLKST does not move
            if st == 0 and not (s & 0x10) and not self.ext_ok():
                return
        elif clks == 2:
            if not self.ext_ok():
                return
            st = 2
        else:
            st = 1
        old = (s >> 2) & 3
        self.r[0x6] = (s & ~0x0C) | (st << 2)
        if old != st or True:
            self._status_changed()

    def _status_changed(self) -> None:
        s = self.r[0x6]
        clkst = (s >> 2) & 3
        st_mode = {0: "FEI" if s & 0x10 else "FEE", 1: "FBI", 2: "PBE" if s & 0x20 else "FBE",
                   3: "PEE"}[clkst]
        if st_mode != self.mode:
            self.mode = st_mode
            self.history.append(st_mode)
        if st_mode in ("FBE", "PBE", "FEE"):
            ref = self.fll_ref_hz()
            if ref is not None and not (31.25e3 <= ref <= 39.0625e3):
                v = (f"MCG: FLL reference {ref / 1e3:.2f} kHz outside 31.25-39.0625 kHz "
                     f"(FRDIV = {(self.r[0x0] >> 3) & 7}, RM 25.5.3.1)")
                if v not in self.machine.violations:
                    self.machine.violations.append(v)
        if self.sim is not None:
            self.sim.update_clocks()

    def next_event_s(self):
        return min((p[0] for p in self.pending), default=None)

    def advance(self, t_s):
        while self.pending:
            self.pending.sort()
            if self.pending[0][0] > t_s:
                break
            tt, f, v = self.pending.pop(0)
            self._apply(f, v, tt)
