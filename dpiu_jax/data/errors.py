"""Validated input: `DataError` and the one text-table reader every format uses.

Everything that touches the file system for the benchmark text files lives here, so every
bad input is reported the same way: `path:line: what is wrong` (or `path: ...` when no single
line is at fault). CLIs catch `DataError` and exit 2.

Reader rules (all formats): whitespace- or tab-separated columns, CRLF tolerated, blank
lines skipped, no header, every value must parse as a finite float.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
from pathlib import Path

import numpy as np


class DataError(Exception):
    """Bad input data. The message names the file and, when one line is at fault, the line.

    Attributes:
      message: what is wrong, without the location.
      path: the file or folder (None for errors not tied to a file, e.g. an unknown dataset).
      line: 1-based line number, or None.
    """

    def __init__(self, message: str, path: str | os.PathLike | None = None,
                 line: int | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        if self.path is not None and line is not None:
            text = f"{self.path}:{line}: {message}"
        elif self.path is not None:
            text = f"{self.path}: {message}"
        else:
            text = message
        super().__init__(text)


@dataclasses.dataclass(frozen=True)
class Table:
    """The numeric content of one text file.

    Attributes:
      path: the file as given to `read_table`.
      values: [R, C] float64, one row per non-blank line.
      lines: [R] int64, the 1-based line number of each row (for error messages).
      sha256: hex digest of the file's bytes.
    """
    path: str
    values: np.ndarray
    lines: np.ndarray
    sha256: str

    def __len__(self) -> int:
        return int(self.values.shape[0])


def read_text(path: str, encoding: str = "utf-8") -> tuple[str, bytes]:
    """(text, raw bytes) of a file; DataError naming the file (and the line of the first bad
    byte) when it cannot be read or is not UTF-8 text ("utf-8-sig" also drops a BOM)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as e:
        raise DataError(f"cannot read file ({e.strerror or e})", path) from None
    try:
        return raw.decode(encoding), raw
    except UnicodeDecodeError as e:
        raise DataError("not UTF-8 text", path, raw[: e.start].count(b"\n") + 1) from None


def read_table(path: str | os.PathLike, ncols: int) -> Table:
    """Read a whitespace-separated numeric table with exactly `ncols` columns.

    Raises DataError (with file and line) on: unreadable / non-UTF-8 file, empty file (no
    non-blank line), wrong column count, non-numeric field, NaN or infinite value.
    """
    path = str(path)
    text, raw = read_text(path)

    rows: list[list[str]] = []
    lines: list[int] = []
    for number, line in enumerate(text.split("\n"), start=1):
        fields = line.split()  # also strips the '\r' of CRLF files
        if not fields:
            continue
        if len(fields) != ncols:
            raise DataError(f"expected {ncols} columns, got {len(fields)}", path, number)
        rows.append(fields)
        lines.append(number)
    if not rows:
        raise DataError("empty file (no data lines)", path)

    try:
        values = np.array(rows, dtype=np.float64)
    except ValueError:
        values = None
    if values is None:  # slow path only to locate the bad field
        for fields, number in zip(rows, lines):
            for col, field in enumerate(fields, start=1):
                try:
                    float(field)
                except ValueError:
                    raise DataError(f"column {col}: non-numeric value {field!r}",
                                    path, number) from None
        raise DataError("could not parse numbers", path)  # pragma: no cover
    finite = np.isfinite(values)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        raise DataError(f"column {c + 1}: non-finite value {rows[r][c]!r}", path, lines[r])
    return Table(path=path, values=values, lines=np.asarray(lines, dtype=np.int64),
                 sha256=hashlib.sha256(raw).hexdigest())


def list_txt_files(folder: str | os.PathLike, names: tuple[str, ...] | None = None) -> list[Path]:
    """The `*.txt` files of a split folder, sorted by name.

    Args:
      folder: the split folder.
      names: if given, only files whose stem is in `names` (each must exist).
    Raises DataError if the folder is missing, holds no `.txt` file, or a named file is missing.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError("split folder not found", folder)
    files = sorted(p for p in folder.glob("*.txt") if p.is_file())
    if not files:
        raise DataError("no .txt files in split folder", folder)
    if names is not None:
        by_stem = {p.stem: p for p in files}
        missing = [n for n in names if n not in by_stem]
        if missing:
            raise DataError(f"missing expected files: {', '.join(sorted(missing))}", folder)
        files = [p for p in files if p.stem in set(names)]
    return files


def relative_name(path: str | os.PathLike, root: str | os.PathLike | None) -> str:
    """`path` relative to `root` (posix form) when it lies under it, else as given."""
    p = Path(path)
    if root is not None:
        try:
            return p.resolve().relative_to(Path(root).resolve()).as_posix()
        except ValueError:
            pass
    return p.as_posix()
