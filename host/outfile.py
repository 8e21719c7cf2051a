"""Output files that are either complete or absent: written to a temporary file in the target's
own directory (so the final rename never crosses a file system: no "Invalid cross-device
link" for an --out on another mount) and renamed over the target only once everything is
written and flushed. A write error (disk full, quota, I/O) removes the temporary file, leaves
any earlier target untouched and becomes one UserError line.

A target that exists and is not a regular file (/dev/stdout, a FIFO, /dev/full) is written
directly: it cannot be replaced by a rename. A target that is a mount point of its own (a
bind-mounted file: the rename fails with EXDEV or EBUSY) gets the finished temporary's bytes
copied into it.
"""
from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path

from .errors import UserError


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


class AtomicFile:
    """with AtomicFile(path, what="--out") as f: f.write(text) ... (text mode, '\\n' lines)."""

    def __init__(self, path, what: str = "", binary: bool = False):
        self.path = Path(path)
        self.what = f"{what} {self.path}" if what else str(self.path)
        self.binary = binary
        self._tmp: str | None = None
        self.f = None

    def __enter__(self):
        mode = "wb" if self.binary else "w"
        kw = {} if self.binary else {"newline": "\n", "encoding": "utf-8"}
        try:
            if self.path.exists() and not self.path.is_file():
                self.f = open(self.path, mode, **kw)
            else:
                fd, self._tmp = tempfile.mkstemp(dir=self.path.parent or ".",
                                                 prefix=f".{self.path.name}.", suffix=".tmp")
                self.f = os.fdopen(fd, mode, **kw)
        except OSError as exc:
            raise UserError(f"{self.what}: cannot write ({_reason(exc)})") from None
        return self

    def write(self, data) -> None:
        try:
            self.f.write(data)
        except OSError as exc:
            self._abort()
            raise UserError(f"{self.what}: cannot write ({_reason(exc)})") from None

    @property
    def name(self) -> str:
        """Path to hand to a library that writes by name (matplotlib's savefig)."""
        return self._tmp or str(self.path)

    def _abort(self) -> None:
        try:
            if self.f is not None:
                self.f.close()
        except OSError:
            pass
        self.f = None
        if self._tmp is not None:
            try:
                os.unlink(self._tmp)
            except OSError:
                pass
            self._tmp = None

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self._abort()
            return False
        try:
            self.f.flush()
            if self._tmp is not None:
                os.fsync(self.f.fileno())
            self.f.close()
            self.f = None
            if self._tmp is not None:
                os.chmod(self._tmp, 0o666 & ~_umask())
                try:
                    os.replace(self._tmp, self.path)
                except OSError as exc:
                    if exc.errno not in (errno.EXDEV, errno.EBUSY):
                        raise
                    # the target is itself a mount point (a bind-mounted file): it cannot
                    # be renamed over, so its content is replaced in place (complete data,
                    # already on disk in the temporary, copied over)
                    with open(self._tmp, "rb") as src, open(self.path, "r+b") as dst:
                        shutil.copyfileobj(src, dst)
                        dst.truncate()
                    os.unlink(self._tmp)
                self._tmp = None
        except OSError as exc:
            self._abort()
            raise UserError(f"{self.what}: cannot write ({_reason(exc)})") from None
        return False


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def write_via_temp(path, writer, what: str = "") -> Path:
    """Call writer(temp_path) (e.g. a savefig), then rename onto path; errors -> UserError."""
    af = AtomicFile(path, what, binary=True)
    with af:
        af.f.close()        # the library opens the temporary by name
        try:
            writer(af.name)
        except OSError as exc:
            af.f = None
            af._abort()
            raise UserError(f"{af.what}: cannot write ({_reason(exc)})") from None
        af.f = open(af.name, "ab")
    return Path(path)
