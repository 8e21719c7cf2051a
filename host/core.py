"""Load the host build of the C core, rebuilding it first when any C source, header or cdef
changed (the hash of all inputs is kept beside the extension, so a stale module is never
imported: an extension cannot be reloaded within one process).

    from host.core import ffi, lib
"""
from __future__ import annotations

import importlib
import sys

from . import corebuild

_STAMP = corebuild.BUILD_DIR / (corebuild.MODULE + ".hash")


def _load():
    want = corebuild.source_hash()
    if corebuild.MODULE not in sys.modules:
        have = _STAMP.read_text().strip() if _STAMP.exists() else ""
        if have != want:
            corebuild.build()
            _STAMP.write_text(want + "\n")
    path = str(corebuild.BUILD_DIR)
    if path not in sys.path:
        sys.path.insert(0, path)
    mod = importlib.import_module(corebuild.MODULE)
    if mod.ffi.string(mod.lib.FWCORE_SOURCE_HASH).decode() != want:
        raise RuntimeError("the C core changed while an older build was loaded: restart Python")
    return mod


_mod = _load()
ffi = _mod.ffi
lib = _mod.lib
