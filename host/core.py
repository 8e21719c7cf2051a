"""Load the host build of the C core, rebuilding it when any C source, header or cdef changed.

    from host.core import ffi, lib
"""
from __future__ import annotations

import importlib
import sys

from . import corebuild


def _load():
    want = corebuild.source_hash()
    path = str(corebuild.BUILD_DIR)
    if path not in sys.path:
        sys.path.insert(0, path)
    try:
        mod = importlib.import_module(corebuild.MODULE)
        if mod.ffi.string(mod.lib.FWCORE_SOURCE_HASH).decode() == want:
            return mod
    except ImportError:
        pass
    corebuild.build()
    sys.modules.pop(corebuild.MODULE, None)
    importlib.invalidate_caches()
    mod = importlib.import_module(corebuild.MODULE)
    have = mod.ffi.string(mod.lib.FWCORE_SOURCE_HASH).decode()
    if have != want:  # an older extension already loaded in this process
        raise RuntimeError("C core changed while loaded: restart the Python process")
    return mod


_mod = _load()
ffi = _mod.ffi
lib = _mod.lib
