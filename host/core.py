"""Load the host build of the C core, rebuilding it first when any C source, header or cdef
changed (the hash of all inputs is kept beside the extension, so a stale module is never
imported: an extension cannot be reloaded within one process).

    from host.core import ffi, lib
"""
from __future__ import annotations

import importlib
import sys
import time

from . import corebuild
from .errors import UserError

# One stamp per interpreter: build/cffi/ of a checkout may hold extensions of several Pythons.
_STAMP = corebuild.BUILD_DIR / f"{corebuild.MODULE}.{sys.implementation.cache_tag}.hash"


def _load():
    want = corebuild.source_hash()
    if corebuild.MODULE not in sys.modules:
        have = _STAMP.read_text().strip() if _STAMP.exists() else ""
        if have != want:
            loud = not corebuild.IN_CHECKOUT     # an installed package says what it does once
            if loud:
                print(f"nwmr-fusion: building the C core for this Python into "
                      f"{corebuild.BUILD_DIR} (once per install, about 10-30 s)...",
                      file=sys.stderr, flush=True)
            t0 = time.monotonic()
            try:
                corebuild.build()
            except corebuild.CoreBuildError as exc:
                raise UserError(str(exc)) from None
            _STAMP.write_text(want + "\n")
            if loud:
                print(f"nwmr-fusion: C core built in {time.monotonic() - t0:.0f} s",
                      file=sys.stderr, flush=True)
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
