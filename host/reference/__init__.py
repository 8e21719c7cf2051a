"""Independent float64 NumPy reference of the C core's algorithms.

Written from the thesis equations, not translated from the C: tests compare the cffi build of the
core with this package step by step. Same interface as :class:`host.core.app.CoreApp`.
"""
from .app import RefApp

__all__ = ["RefApp"]
