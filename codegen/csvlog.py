"""The one CSV reader of every numeric log tool: `host replay`, `host plot`, `host calibrate --csv`,
`python -m codegen calibrate-mag|-accel|-gyro` and `host evaluate`.

It lives in codegen/ because codegen must not import host while host already imports codegen;
it needs nothing but the standard library and NumPy. It reads

* plain or gzip-compressed files (recognised by their magic bytes, whatever the name), UTF-8
  with or without a byte-order mark;
* a header row (names stripped, optionally case-folded), then data rows; blank lines and
  lines starting with '#' are skipped anywhere but keep the line numbering of the rest;
* in chunks of ``chunk_rows`` physical lines, so a log of any length streams in constant
  memory (``CsvReader`` is an iterator of chunks; ``read_columns`` concatenates them);
* in bulk: each chunk is parsed with ``numpy.loadtxt``'s C tokenizer; only when that fails, or
  finds a non-finite or out-of-range value, is the chunk re-read row by row with ``csv`` and
  ``float()`` to name the exact line, column and cell (so the checks and messages are those of
  a row-by-row reader, at bulk speed);
* fields of any size (no ``_csv.Error: field larger than field limit``); a cell quoted in a
  message is cut to 40 characters.

Problems raise ``CsvError`` (a ValueError) with a ``kind`` and the facts (path, line, column,
cell); each tool words the message in its own established style (``CsvError.message`` is a
neutral default).
"""
from __future__ import annotations

import csv
import gzip
import io
import itertools
import math
import operator
import sys
import zlib
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

FLOAT32_MAX = 3.4028234663852886e38
CHUNK_ROWS = 1 << 16
_SPECIAL_START = frozenset("#\r\n \t,\"'\ufeff") | {""}
_first = operator.itemgetter(0)    # a line read from a file is never empty (it has its newline
#                                    or is the last one, with text)


def show_cell(cell: str, limit: int = 40) -> str:
    """repr of a cell for an error message, cut to ``limit`` characters."""
    if len(cell) <= limit:
        return repr(cell)
    return repr(cell[:limit]) + f"... ({len(cell)} characters)"


class CsvError(ValueError):
    """kind: 'read' (cannot open/read, with reason), 'decode' (not UTF-8 text), 'empty' (no
    header), 'missing' (columns), 'short' (row without the column), 'text' (not a number),
    'nonfinite', 'range' (|x| > float32 max), 'nodata' (header but no rows)."""

    def __init__(self, kind: str, path, *, line: int | None = None, column: str | None = None,
                 cell: str | None = None, missing: Sequence[str] = (),
                 header: Sequence[str] = (), reason: str = ""):
        self.kind, self.path, self.line, self.column, self.cell = kind, Path(path), line, column, cell
        self.missing, self.header, self.reason = list(missing), list(header), reason
        super().__init__(self.message)

    @property
    def cell_text(self) -> str:
        return show_cell(self.cell or "")

    @property
    def message(self) -> str:
        p = self.path
        if self.kind == "read":
            return f"{p}: cannot read ({self.reason})"
        if self.kind == "decode":
            return f"{p}: not a UTF-8 text file"
        if self.kind == "empty":
            return f"{p}: empty file (no header row)"
        if self.kind == "missing":
            return f"{p}: missing column(s) {', '.join(self.missing)}"
        if self.kind == "nodata":
            return f"{p}: no data rows"
        what = {"short": "is missing in this row", "text": f"{self.cell_text} is not a number",
                "nonfinite": f"{self.cell_text} is not finite",
                "range": f"{self.cell_text} is outside the float32 range (|x| <= 3.4e38)"}
        return f"{p}:{self.line}: column {self.column!r}: {what[self.kind]}"


def _is_gzip(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(2) == b"\x1f\x8b"


def open_text(path) -> io.TextIOBase:
    """Text stream of a plain or gzip file (UTF-8, BOM dropped); CsvError('read') on failure."""
    p = Path(path)
    try:
        raw = gzip.open(p, "rb") if _is_gzip(p) else open(p, "rb")
    except OSError as exc:
        raise CsvError("read", p, reason=exc.strerror or str(exc)) from None
    return io.TextIOWrapper(raw, encoding="utf-8-sig", newline=None)


def _csv_cells(line: str) -> list[str]:
    """One physical line split as the csv module does, with no field size limit."""
    old = csv.field_size_limit()
    try:
        csv.field_size_limit(sys.maxsize)
        return next(csv.reader([line]), [])
    except csv.Error:
        return line.rstrip("\r\n").split(",")
    finally:
        csv.field_size_limit(old)


def _skip(line: str) -> bool:
    """Blank (also only commas/quotes) or comment line."""
    s = line.strip()
    return not s.strip(",\"' \t") or s.lstrip("\"'").startswith("#")


class CsvReader:
    """Chunks (line numbers (k,), values (k, len(columns))) of the named columns of a log.

    columns = required (None: every header column) + the optional ones the header has
    (``self.columns``). ``finite``:
    column names whose values must be finite (default: every required one); ``float32``:
    refuse finite values beyond float32 range in those columns (the core and firmware are
    float32); ``fold_case``: match header names case-insensitively."""

    def __init__(self, path, required: Sequence[str] | None, optional: Sequence[str] = (), *,
                 finite: Sequence[str] | None = None, float32: bool = True,
                 fold_case: bool = False, chunk_rows: int | None = None):
        self.path = Path(path)
        self.chunk_rows = int(CHUNK_ROWS if chunk_rows is None else chunk_rows)
        self._f = open_text(self.path)
        self._lineno = 0
        key = (lambda s: s.strip().lower()) if fold_case else (lambda s: s.strip())
        header_line = self._first_row()
        if header_line is None:
            self.close()
            raise CsvError("empty", self.path)
        self.header = [key(h) for h in _csv_cells(header_line)]
        self.header_line = self._lineno
        if required is None:
            required = list(dict.fromkeys(self.header))
        missing = [c for c in required if key(c) not in self.header]
        if missing:
            self.close()
            raise CsvError("missing", self.path, missing=missing, header=self.header)
        self.columns = list(required) + [c for c in optional if key(c) in self.header]
        self.index = [self.header.index(key(c)) for c in self.columns]
        fin = set(required if finite is None else finite)
        self._check = np.array([c in fin for c in self.columns], bool)
        self.float32 = float32
        self.rows = 0

    # -- file handling ------------------------------------------------------------------------
    def _readlines(self, n: int) -> list[str]:
        try:
            return list(itertools.islice(self._f, n))
        except UnicodeDecodeError:
            raise CsvError("decode", self.path) from None
        except (OSError, EOFError, zlib.error) as exc:
            reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
            raise CsvError("read", self.path, reason=reason) from None

    def _first_row(self) -> str | None:
        while True:
            got = self._readlines(1)
            if not got:
                return None
            self._lineno += 1
            if not _skip(got[0]):
                return got[0]

    def close(self) -> None:
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- chunks -------------------------------------------------------------------------------
    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        while True:
            raw = self._readlines(self.chunk_rows)
            if not raw:
                return
            base = self._lineno + 1
            self._lineno += len(raw)
            if _SPECIAL_START.isdisjoint(map(_first, raw)):
                # no line of the chunk can be blank or a comment (the usual case): no loop
                keep = raw
                lines = np.arange(base, base + len(raw), dtype=np.int64)
            else:
                nums, keep = [], []
                for i, ln in enumerate(raw):
                    if ln[:1] in _SPECIAL_START and _skip(ln):
                        continue
                    nums.append(base + i)
                    keep.append(ln)
                if not keep:
                    continue
                lines = np.asarray(nums, np.int64)
            data = self._parse(lines, keep)
            self.rows += len(data)
            yield lines, data

    def _parse(self, lines: np.ndarray, keep: list[str]) -> np.ndarray:
        try:
            data = np.loadtxt(keep, delimiter=",", usecols=self.index, ndmin=2, dtype=float,
                              comments=None, quotechar=None, encoding=None)
        except (ValueError, IndexError):
            return self._parse_rows(lines, keep)
        if data.shape != (len(keep), len(self.index)):
            return self._parse_rows(lines, keep)
        chk = data[:, self._check]
        bad = ~np.isfinite(chk)
        if self.float32:
            bad |= np.abs(chk) > FLOAT32_MAX
        if bad.any():
            r = int(np.flatnonzero(bad.any(axis=1))[0])
            self._parse_rows(lines[r:r + 1], keep[r:r + 1])      # raises with the exact cell
        return data

    def _parse_rows(self, lines: np.ndarray, keep: list[str]) -> np.ndarray:
        """Row-by-row reading with the exact error of the first bad cell."""
        out = np.empty((len(keep), len(self.index)))
        for r, (li, ln) in enumerate(zip(lines.tolist(), keep)):
            cells = _csv_cells(ln)
            for j, (col, k) in enumerate(zip(self.columns, self.index)):
                if k >= len(cells):
                    raise CsvError("short", self.path, line=li, column=col)
                cell = cells[k].strip()
                try:
                    v = float(cell)
                except ValueError:
                    raise CsvError("text", self.path, line=li, column=col, cell=cell) from None
                if self._check[j]:
                    if not math.isfinite(v):
                        raise CsvError("nonfinite", self.path, line=li, column=col, cell=cell)
                    if self.float32 and abs(v) > FLOAT32_MAX:
                        raise CsvError("range", self.path, line=li, column=col, cell=cell)
                out[r, j] = v
        return out


def read_columns(path, required: Sequence[str] | None, optional: Sequence[str] = (),
                 **kw) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Whole-file form: (line numbers (n,), values (n, k), column names)."""
    with CsvReader(path, required, optional, **kw) as rd:
        parts = list(rd)
        cols = rd.columns
    if not parts:
        return np.zeros(0, np.int64), np.zeros((0, len(cols))), cols
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]), cols)
