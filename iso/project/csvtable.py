"""The CSV layer of a project folder (FORMAT.md): one file read whole into columns of text, with its line numbers.

Rules, as FORMAT.md states them and as every project CSV is read:

* UTF-8 (a leading byte-order mark is accepted), comma-separated, one header row; quoted fields as in RFC 4180.
* A line whose first non-blank character is ``#`` is a comment; a line holding only blanks is skipped too.
  Comments are whole lines only: a ``#`` after data is part of the value.
* Every data row has exactly as many fields as the header; blanks around a field are stripped.
* Every error names the file, the physical line (1-based, comments and blank lines counted) and the column.

Reading is built for 10^5-10^6 rows: the text is split in one pass (the ``csv`` module only when a quote occurs)
and columns are converted to numbers with numpy; per-row Python work is a few list comprehensions.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from iso.errors import InputError, shown
from iso.textio import atomic_output, read_text

#: The smallest standard deviation an input may give: its weight 1/sigma^2 (and products of a few of them) must be
#: a finite float64 (a sigma of 5e-324 would be an infinite weight in the adjustment).
MIN_SIGMA = 1e-100


class CsvTable:
    """A CSV file's data rows by column (raw text), with the physical line of every row for messages."""

    def __init__(self, path: Path, header: tuple[str, ...], header_line: int, columns: dict[str, list[str]],
                 lines: np.ndarray, blanks: bool = True):
        self.path = path
        self._blanks = blanks  # whether any field may carry blanks to strip
        self.header = header
        self.header_line = header_line
        self._columns = columns
        self.lines = lines  # (N,) int: physical 1-based line of each data row

    def __len__(self) -> int:
        return len(self.lines)

    def has(self, name: str) -> bool:
        return name in self._columns

    def error(self, message: str, row: int | None = None, column: str | None = None) -> InputError:
        """An InputError at data row ``row`` (0-based; None: the header) and ``column``."""
        line = self.header_line if row is None else int(self.lines[row])
        return InputError(message, file=self.path, line=line, column=column)

    def raw(self, name: str) -> list[str]:
        return self._columns[name]

    def text(self, name: str, *, default: str | None = None) -> np.ndarray:
        """Column ``name`` as stripped text (object array). Empty values are an error unless ``default`` is given
        (then they, and a missing optional column, take it)."""
        if name not in self._columns:
            if default is None:
                raise self.error("missing column", column=name)
            return np.full(len(self), default, dtype=object)
        raw = self._columns[name]
        values = np.array([s.strip() for s in raw] if self._blanks else raw, dtype=object)
        empty = values == ""
        if empty.any():
            if default is None:
                raise self.error("empty value", row=int(np.argmax(empty)), column=name)
            values[empty] = default
        return values

    def floats(self, name: str, *, default: float | np.ndarray | None = None) -> np.ndarray:
        """Column ``name`` as finite floats. A missing column, or an empty value, takes ``default`` (scalar or
        per-row array); without a default both are errors. Non-numbers, NaN and infinities are errors."""
        n = len(self)
        if name not in self._columns:
            if default is None:
                raise self.error("missing column", column=name)
            return np.broadcast_to(np.asarray(default, dtype=float), (n,)).copy()
        raw = self._columns[name]
        try:
            values = np.array(raw, dtype=float)
        except ValueError:
            values = self._floats_slow(name, raw, default)
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise self.error(f"value {shown(raw[i].strip())} is not a finite number", row=i, column=name)
        return values

    def _floats_slow(self, name: str, raw: list[str], default) -> np.ndarray:
        """After the vectorised conversion failed: empty values take ``default``, the rest must be numbers."""
        stripped = np.array([s.strip() for s in raw], dtype=object)
        empty = stripped == ""
        if empty.any() and default is None:
            raise self.error("empty value", row=int(np.argmax(empty)), column=name)
        values = np.broadcast_to(np.asarray(default if default is not None else np.nan, dtype=float),
                                 (len(raw),)).copy()
        try:
            values[~empty] = np.array(stripped[~empty].tolist(), dtype=float)
        except ValueError:
            for i in np.flatnonzero(~empty):
                try:
                    values[i] = float(stripped[i])
                except ValueError:
                    raise self.error(f"value {shown(stripped[i])} is not a number", row=int(i), column=name) from None
        return values

    def check_range(self, name: str, values: np.ndarray, lo: float, hi: float, what: str = "value"):
        """Error at the first value outside [lo, hi]."""
        bad = (values < lo) | (values > hi)
        if bad.any():
            i = int(np.argmax(bad))
            raise self.error(f"{what} {float(values[i])!r} is outside [{lo:g}, {hi:g}]", row=i, column=name)

    def check_positive(self, name: str, values: np.ndarray):
        """Error at the first value <= 0 or below :data:`MIN_SIGMA` (standard deviations)."""
        bad = ~(values >= MIN_SIGMA)
        if bad.any():
            i = int(np.argmax(bad))
            v = float(values[i])
            raise self.error(f"a standard deviation must be > 0, got {v!r}" if not v > 0 else
                             f"a standard deviation must be > 0 and at least {MIN_SIGMA:g} (its weight 1/sigma^2 "
                             f"must be a finite number), got {v!r}", row=i, column=name)

    def check_unique(self, name: str, values: np.ndarray, what: str):
        """Error at the second occurrence of the first repeated value."""
        if len(set(values.tolist())) == len(values):
            return
        seen: dict = {}
        for i, v in enumerate(values.tolist()):
            if v in seen:
                raise self.error(f"duplicate {what} {shown(v)} (first on line {int(self.lines[seen[v]])})", row=i,
                                 column=name)
            seen[v] = i


def _decode(path: Path) -> str:
    """The file as text (:func:`iso.textio.read_text`), without a byte-order mark, with "\n" line ends."""
    text = read_text(path)
    if text.startswith("\ufeff"):
        text = text[1:]
    return text.replace("\r\n", "\n")


def _columns_unquoted(path: Path, data: str, numbers: np.ndarray, header: tuple[str, ...]) -> list[list[str]]:
    """Data lines joined by "\\n", without quotes -> columns. The row widths are checked on the byte positions of
    commas and newlines (vectorised); then one split of the whole text gives every field."""
    width = len(header)
    buf = np.frombuffer(data.encode("utf-8"), dtype=np.uint8)
    ends = np.append(np.flatnonzero(buf == 10), len(buf))
    commas_before = np.searchsorted(np.flatnonzero(buf == 44), ends)
    counts = np.diff(commas_before, prepend=0)
    bad = counts != width - 1
    if bad.any():
        i = int(np.argmax(bad))
        _raise_width(path, int(numbers[i]), int(counts[i]) + 1, header)
    flat = data.replace("\n", ",").split(",")
    return [flat[j::width] for j in range(width)]


def _columns_quoted(path: Path, lines: list[str], numbers: np.ndarray, header: tuple[str, ...]) -> list[list[str]]:
    """Data lines with quotes somewhere -> columns, through the csv module (RFC 4180 quoting)."""
    width = len(header)
    rows = []
    reader = csv.reader(lines, skipinitialspace=True, strict=True)
    try:
        for k, fields in enumerate(reader):
            if reader.line_num != k + 1:
                raise InputError("a quoted field may not span lines", file=path, line=int(numbers[k]))
            if len(fields) != width:
                _raise_width(path, int(numbers[k]), len(fields), header)
            rows.append(fields)
    except csv.Error as exc:
        line = int(numbers[min(max(reader.line_num, 1), len(lines)) - 1])
        raise InputError(f"malformed CSV: {exc}", file=path, line=line) from None
    return [list(c) for c in zip(*rows)] if rows else [[] for _ in header]


def _raise_width(path: Path, line: int, got: int, header: tuple[str, ...]):
    column = header[got] if got < len(header) else None  # the first column without a value
    raise InputError(f"row has {got} fields, the header has {len(header)}", file=path, line=line, column=column)


def _is_data(line: str) -> bool:
    """Not blank and not a comment (first non-blank character '#')."""
    if line and line[0] not in "# \t":
        return True
    s = line.strip()
    return bool(s) and s[0] != "#"


def _header(path: Path, text: str) -> tuple[str, int, str]:
    """-> (header line text, its 1-based number, the text after it)."""
    pos, number = 0, 1
    while True:
        end = text.find("\n", pos)
        line = text[pos:] if end < 0 else text[pos:end]
        if _is_data(line):
            return line, number, "" if end < 0 else text[end + 1:]
        if end < 0:
            raise InputError("no header row (the file is empty or only comments)", file=path)
        pos, number = end + 1, number + 1


def _data_lines(body: str, first_line: int) -> tuple[str, np.ndarray]:
    """The text after the header -> (its data lines joined by "\\n", their physical line numbers)."""
    if body.endswith("\n"):
        body = body[:-1]
    if not body:
        return "", np.zeros(0, dtype=np.int64)
    special = body[0] in "#\n \t" or any(m in body for m in ("\n#", "\n\n", "\n ", "\n\t"))
    if not special:  # the common case: every line is a data row
        return body, first_line + np.arange(body.count("\n") + 1, dtype=np.int64)
    lines = body.split("\n")
    keep = [i for i, s in enumerate(lines) if _is_data(s)]
    return "\n".join(lines[i] for i in keep), first_line + np.asarray(keep, dtype=np.int64)


def read_csv_table(path: str | Path, required: Sequence[str], optional: Sequence[str] = ()) -> CsvTable:
    """Read a project CSV whole. The header must hold every ``required`` column, may hold ``optional`` ones, and
    nothing else (unknown, misspelt or repeated columns are errors)."""
    path = Path(path)
    header_text, header_line, body = _header(path, _decode(path))
    try:
        header_fields = next(csv.reader([header_text], skipinitialspace=True, strict=True))
    except csv.Error as exc:
        raise InputError(f"malformed CSV header: {exc}", file=path, line=header_line) from None
    header = tuple(h.strip() for h in header_fields)
    for j, name in enumerate(header):
        if name == "":
            raise InputError(f"empty column name (field {j + 1} of the header)", file=path, line=header_line)
        if name in header[:j]:
            raise InputError("column appears twice in the header", file=path, line=header_line, column=name)
        if name not in required and name not in optional:
            expected = ", ".join(list(required) + list(optional))
            raise InputError(f"unknown column (expected: {expected})", file=path, line=header_line, column=name)
    for name in required:
        if name not in header:
            raise InputError("missing column", file=path, line=header_line, column=name)
    data, lines = _data_lines(body, header_line + 1)
    if len(lines) == 0:
        columns = [[] for _ in header]
    elif '"' in data:
        columns = _columns_quoted(path, data.split("\n"), lines, header)
    else:
        columns = _columns_unquoted(path, data, lines, header)
    return CsvTable(path, header, header_line, dict(zip(header, columns)), lines, blanks=any(
        c in data for c in " \t\r\f\v"))


def write_csv(path: str | Path, header: Sequence[str], columns: Sequence[Sequence[str]], comments: Sequence[str] = ()):
    """Write text columns as a project CSV (UTF-8, "\\n" line ends); fields are quoted only where they must be,
    and a row whose first field starts with ``#`` is quoted whole, so that it cannot read as a comment. Written
    atomically (:func:`iso.textio.atomic_output`): an error or a kill mid-write leaves an earlier file intact."""
    path = Path(path)
    with atomic_output(path, "w", encoding="utf-8", newline="") as fh:
        for c in comments:
            fh.write(f"# {c}\n")
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(header)
        if columns and any(str(v)[:1] == "#" for v in columns[0]):
            quoted = csv.writer(fh, lineterminator="\n", quoting=csv.QUOTE_ALL)
            for row in zip(*columns):
                (quoted if str(row[0])[:1] == "#" else writer).writerow(row)
        else:
            writer.writerows(zip(*columns))
