"""Small numeric helpers shared by the design modules."""
from __future__ import annotations

import numpy as np


def clean_roundoff(m, rtol: float = 1e-12) -> np.ndarray:
    """Zero the entries a Riccati solver leaves at round-off level (|x| < rtol * max|M|), so
    structural zeros of the models (the decoupled axes of (3.5), the block-diagonal tilt model
    (5.21)) stay exact zeros in the headers instead of 1e-16 noise."""
    a = np.array(m, dtype=float)
    tol = rtol * max(float(np.max(np.abs(a))) if a.size else 0.0, 1e-300)
    a[np.abs(a) < tol] = 0.0
    return a
