"""Reference trajectories of [trajectories] in the segment form of firmware/core/include/trajectory.h.

A config segment is { line_m = d }, { arc_s = T, w_rad_s = w } or { turn_rad = a }; the C core
takes rows {turn_rad, duration_s, v_m_s, w_rad_s} where turn_rad is an instantaneous heading change
applied at the segment start. Normalisation: line -> {0, d/|v|, v, 0}; arc -> {0, T, v, w}; a
turn is added to the NEXT row's turn_rad (consecutive turns sum); turns after the last line or arc
become one zero-duration row {a, 0, 0, 0}.
"""
from __future__ import annotations

from dataclasses import dataclass

from .config import TrajectoryCfg


@dataclass(frozen=True)
class Trajectory:
    """A normalised trajectory: ``segments`` are (turn_rad, duration_s, v_m_s, w_rad_s) rows."""
    name: str
    ident: str
    index: int                  # TRAJ_ID_<ident>: position in the config
    v_m_s: float
    start: tuple[float, float, float]
    segments: tuple[tuple[float, float, float, float], ...]

    @property
    def duration_s(self) -> float:
        return float(sum(s[1] for s in self.segments))


def normalise(cfg: TrajectoryCfg, index: int) -> Trajectory:
    """Turn the config segments of one trajectory into traj_segment_t rows."""
    rows: list[tuple[float, float, float, float]] = []
    pending = 0.0
    trailing = False
    for seg in cfg.segments:
        if seg.kind == "turn":
            pending += seg.value
            trailing = True
            continue
        if seg.kind == "line":
            rows.append((pending, seg.value / abs(cfg.v_m_s), cfg.v_m_s, 0.0))
        else:  # arc
            rows.append((pending, seg.value, cfg.v_m_s, seg.w_rad_s))
        pending = 0.0
        trailing = False
    if trailing:
        rows.append((pending, 0.0, 0.0, 0.0))
    return Trajectory(name=cfg.name, ident=cfg.ident, index=index, v_m_s=cfg.v_m_s,
                      start=tuple(cfg.start), segments=tuple(rows))  # type: ignore[arg-type]
