"""Seeded mutations of valid input files, for the fuzz tests of every reader (tests/unit/test_fuzz_readers.py).

Each mutator takes a :class:`random.Random` and the valid file's bytes and returns a :class:`Mutation`: the new
bytes, a label that says what was done (for the failure report), and whether the change keeps the meaning of the
file (``preserving``: a reader must then give exactly the result of the valid file). No third-party fuzzing
library: the cases are reproducible from the seed, the reader's name and the case number alone.

The mutations, by family:

* bytes: truncation at a random offset, deleted or inserted bytes, a flipped byte, NUL bytes, bytes that are not
  UTF-8, the text re-encoded as Latin-1 (with a non-ASCII character in it) or UTF-16, an empty file, a very long
  line;
* text (any format): CRLF or CR line ends, a UTF-8 byte-order mark, comment and blank lines (where the format has
  them), a deleted, repeated or swapped line;
* CSV: a field set to a hostile value (text in a number column, NaN, +-inf, 1e308, 1e400, negative and zero
  values, huge digit strings, quotes, separators), a repeated row or id, the columns reordered (preserving),
  missing or extra columns and fields, header only, comments only, quoting and blanks around fields (preserving),
  a very long field;
* TOML: a value replaced by a hostile TOML value (wrong type, NaN, inf, 1e400, huge integers, wrong shapes,
  dates, CRSs that exist but do not fit, very long strings), keys renamed, deleted or repeated, unknown tables;
* JSON: a value at a random path replaced by a hostile JSON value (NaN, Infinity, 1e400, 10^400, strings for
  numbers, booleans, null, wrong shapes, deep nesting), keys deleted, repeated or reordered (preserving);
* whitespace-separated records (DEM grids, IGN/Borea files): a token replaced by a hostile token, tokens
  dropped or added, records repeated.
"""

from __future__ import annotations

import json
import random
import re
from dataclasses import dataclass

#: Length of the "very long" field or line, characters (a megabyte keeps each case within a few milliseconds).
LONG_LINE_CHARS = 1_000_000
#: Nesting depth of the "deeply nested" JSON value (far beyond Python's recursion limit).
DEEP_NESTING = 100_000

#: Hostile values of a CSV field or a whitespace-separated token.
HOSTILE_TOKENS = (
    "", " ", "abc", "x1", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "-Infinity", "1e308", "-1e308",
    "1.7976931348623157e308", "1e400", "-1e400", "1e-400", "5e-324", "0", "-0", "0.0", "-1", "-0.5", "-1e-9",
    "1e9", "1e15", "-1e15", "1,5", "1;5", "0x1A", "1_000", "1e", "1e+", ".", "-", "+", "1.2.3", "--1", "١٢٣",
    "５", "True", "None", "null", '"', '""', "'", "#", "# x", "\t", "é", "\u00a0", "\u2212" "1", "9" * 400,
    "1" * 5000, "0." + "0" * 400 + "1", "1e-5", "-180.5", "360.5", "-90.0001", "90.0001", "1e5", "-1e5",
)
#: Hostile TOML values (right-hand sides of ``key = value``).
HOSTILE_TOML = (
    "nan", "+nan", "-nan", "inf", "-inf", "1e400", "-1e400", "1e308", "-1e308", "1e-400", "0", "0.0", "-0.0",
    "-1", "-3.5", "1e9", "99999999999999999999999", "1" + "0" * 400, "-" + "9" * 400, '"text"', '""', '"  "',
    "true", "false", "[]", "[1]", "[1, 2]", "[1, 2, 3, 4]", "[nan, 0, 0]", "[inf, 1, 1]", "[1e400, 0, 0]",
    "[-1, -1, -1]", "[0, 0, 0]", '["a", "b", "c"]', "[true, false, true]", "[[1, 0, 0], [0, 1, 0]]",
    "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "[[2, 0, 0], [0, 1, 0], [0, 0, 1]]", "[[1, 0, 0], [0, 1, 0], [0, 0, -1]]",
    "[[1, 0, 0], [0, 1, 0], [0, 0, nan]]", "[[1, 2, 3], [4, 5], [6]]", "[1, [2, 3], 4]", "{a = 1}", "{}",
    "1979-05-27T07:32:00Z", "1979-05-27", "07:32:00", '"EPSG:99999"', '"EPSG:4326"', '"EPSG:4979"',
    '"EPSG:32748"', '"EPSG:2154"', '"EPSG:4978"', '"EPSG:3857"', '"EPSG:5773"', '"EPSG:4269"',
    '"+proj=longlat +datum=WGS84 +no_defs"', '"garbage"', '"auto"', '"rph-ned"', '"opk"', '"pok"', '"strip"',
    '"random-walk"', '"none"', '"orthometric"', '"iso-project/2"', '"' + "a" * 100_000 + '"', "0x10", "0o7",
    "1_000", '"\\u0000"', '"é"', '"main"', "[26.25, 105.93, 1e308]", "[26.25, 105.93, -1e7]", "[90, 180, 0]",
)
#: Hostile JSON values, as JSON text.
HOSTILE_JSON = (
    "NaN", "Infinity", "-Infinity", "1e400", "-1e400", "1" + "0" * 400, "-" + "9" * 400, "1e308", "-1e308",
    "1e-400", "0", "-1", "2.5", '"1.5"', '""', '"text"', "true", "false", "null", "[]", "{}", "[1, 2]",
    "[1, 2, 3, 4]", '["1", "2", "3"]', "[true, false, true]", "[null, 0, 0]", "[NaN, 0, 0]", "[1e400, 0, 0]",
    "[1e308, 1e308, 1e308]", "[[1, 0, 0], [0, 1, 0]]", "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]",
    "[[-1, 0, 0], [0, 1, 0], [0, 0, 1]]", "[[1, 2, 0], [0, 1, 0], [0, 0, 1]]", "[[1e308, 0, 0], [0, 1e308, 0], "
    "[0, 0, 1e308]]", "[[1e308, 1e308, 1e308], [1e308, 1e308, 1e308], [1e308, 1e308, 1e308]]",
    "[[1e-320, 0, 0], [0, 1e-320, 0], [0, 0, 1e-320]]", '[["1", "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]',
    "[[1, 0, 0], [0, 1, 0], [0, 0]]", '{"a": 1}', "[" * 50 + "]" * 50, "[" * DEEP_NESTING + "]" * DEEP_NESTING,
    '{"a": ' * 2000 + "1" + "}" * 2000, '"' + "a" * 100_000 + '"',
)
#: Non-ASCII text put into a file that is then written as Latin-1.
NON_ASCII = "Borée é ñ ü °"


@dataclass(frozen=True)
class Mutation:
    data: bytes
    label: str
    preserving: bool = False


# ------------------------------------------------------------------------------------------------------ bytes
def byte_mutation(rng: random.Random, data: bytes) -> Mutation:
    """A mutation that knows nothing of the format."""
    n = len(data)
    kind = rng.choice(("truncate", "truncate", "truncate", "delete", "insert", "flip", "nul", "not-utf8",
                       "latin-1", "utf-16", "empty", "long-line", "whitespace-only", "binary"))
    if kind == "truncate":
        at = rng.randrange(0, n + 1)
        return Mutation(data[:at], f"truncated at byte {at} of {n}")
    if kind == "delete":
        at = rng.randrange(0, max(n, 1))
        k = rng.randint(1, 64)
        return Mutation(data[:at] + data[at + k:], f"{k} bytes deleted at {at}")
    if kind == "insert":
        at = rng.randrange(0, n + 1)
        blob = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        return Mutation(data[:at] + blob + data[at:], f"bytes {blob!r} inserted at {at}")
    if kind == "flip" and n:
        at = rng.randrange(n)
        b = data[at] ^ (1 << rng.randrange(8))
        return Mutation(data[:at] + bytes([b]) + data[at + 1:], f"byte {at} flipped to 0x{b:02x}")
    if kind == "nul":
        at = rng.randrange(0, n + 1)
        return Mutation(data[:at] + b"\x00" * rng.randint(1, 4) + data[at:], f"NUL bytes at {at}")
    if kind == "not-utf8":
        at = rng.randrange(0, n + 1)
        bad = rng.choice((b"\xff", b"\xc3", b"\xe9", b"\xed\xa0\x80", b"\xf8\x88\x80\x80\x80", b"\x80"))
        return Mutation(data[:at] + bad + data[at:], f"invalid UTF-8 {bad!r} at {at}")
    if kind == "latin-1":
        text = data.decode("utf-8", errors="replace")
        at = rng.randrange(0, len(text) + 1)
        text = text[:at] + NON_ASCII + text[at:]
        return Mutation(text.encode("latin-1", errors="replace"), f"Latin-1 with {NON_ASCII!r} at char {at}")
    if kind == "utf-16":
        enc = rng.choice(("utf-16", "utf-16-le", "utf-16-be", "utf-32"))
        return Mutation(data.decode("utf-8", errors="replace").encode(enc), f"encoded as {enc}")
    if kind == "empty":
        return Mutation(b"", "empty file")
    if kind == "long-line":
        at = rng.randrange(0, n + 1)
        filler = rng.choice((b"a", b"1", b",", b" ", b"[", b'"', b"#"))
        return Mutation(data[:at] + filler * LONG_LINE_CHARS + data[at:], f"{LONG_LINE_CHARS} x {filler!r} at {at}")
    if kind == "whitespace-only":
        return Mutation(rng.choice((b"\n", b"\n\n\n", b"   \n\t\n", b"\r\n")), "only whitespace")
    blob = bytes(rng.randrange(256) for _ in range(rng.randint(1, 2048)))
    return Mutation(blob, f"{len(blob)} random bytes")


def text_mutation(rng: random.Random, data: bytes, comment: str | None, crlf_ok: bool = True) -> Mutation:
    """Line-level mutations of a text file; ``comment`` is its comment prefix (None: it has none)."""
    text = data.decode("utf-8")
    lines = text.split("\n")
    kind = rng.choice(("crlf", "cr", "bom", "comment", "blank", "delete-line", "repeat-line", "swap-lines",
                       "no-final-newline", "trailing-blanks"))
    if kind == "crlf":
        return Mutation(text.replace("\n", "\r\n").encode(), "CRLF line ends", preserving=crlf_ok)
    if kind == "cr":
        return Mutation(text.replace("\n", "\r").encode(), "CR line ends (old Mac)")
    if kind == "bom":
        return Mutation(b"\xef\xbb\xbf" + data, "UTF-8 byte-order mark", preserving=True)
    if kind == "comment" and comment is not None:
        at = rng.randrange(0, len(lines) + 1)
        body = rng.choice(("", " a comment", " x,y,z", " ,,,,", ' "quoted', " é ü", " " + "c" * LONG_LINE_CHARS))
        lines.insert(at, comment + body)
        return Mutation("\n".join(lines).encode(), f"comment line inserted at line {at + 1}", preserving=True)
    if kind == "blank" and comment is not None:
        at = rng.randrange(0, len(lines) + 1)
        lines.insert(at, rng.choice(("", "   ", "\t")))
        return Mutation("\n".join(lines).encode(), f"blank line inserted at line {at + 1}", preserving=True)
    if kind == "repeat-line" and lines:
        at = rng.randrange(len(lines))
        lines.insert(at, lines[at])
        return Mutation("\n".join(lines).encode(), f"line {at + 1} repeated")
    if kind == "swap-lines" and len(lines) > 1:
        i, j = rng.sample(range(len(lines)), 2)
        lines[i], lines[j] = lines[j], lines[i]
        return Mutation("\n".join(lines).encode(), f"lines {i + 1} and {j + 1} swapped")
    if kind == "no-final-newline":
        return Mutation(text.rstrip("\n").encode(), "no final newline", preserving=True)
    if kind == "trailing-blanks":
        return Mutation(text.replace("\n", "  \n").encode(), "blanks at every line end", preserving=True)
    if not lines:
        return Mutation(b"", "empty file")
    at = rng.randrange(len(lines))
    del lines[at]
    return Mutation("\n".join(lines).encode(), f"line {at + 1} deleted")


# -------------------------------------------------------------------------------------------------------- CSV
def _csv_split(text: str):
    lines = text.split("\n")
    data_rows = [i for i, s in enumerate(lines) if s.strip() and not s.lstrip().startswith("#")]
    return lines, data_rows[0], data_rows[1:]


def csv_mutation(rng: random.Random, data: bytes) -> Mutation:
    """A mutation of a project CSV that knows its header and rows (no quoted fields in the valid file)."""
    text = data.decode("utf-8")
    lines, h, rows = _csv_split(text)
    header = lines[h].split(",")
    width = len(header)
    kind = rng.choice(("field", "field", "field", "field", "repeat-row", "repeat-id", "reorder", "drop-column",
                       "extra-column", "drop-field", "extra-field", "header-only", "comments-only", "quote",
                       "blanks", "long-field", "swap-header", "rename-column", "repeat-header", "no-rows-comment"))
    if kind in ("field", "long-field", "quote", "blanks", "drop-field", "extra-field", "repeat-row",
                "repeat-id") and not rows:
        kind = "header-only"
    if kind == "field":
        r, c = rng.choice(rows), rng.randrange(width)
        fields = lines[r].split(",")
        value = rng.choice(HOSTILE_TOKENS)
        fields[c] = value
        lines[r] = ",".join(fields)
        return Mutation("\n".join(lines).encode(), f"line {r + 1} {header[c]} = {value[:40]!r}")
    if kind == "long-field":
        r, c = rng.choice(rows), rng.randrange(width)
        fields = lines[r].split(",")
        fields[c] = fields[c] + rng.choice(("0", "7", "a", " ")) * LONG_LINE_CHARS
        lines[r] = ",".join(fields)
        return Mutation("\n".join(lines).encode(), f"line {r + 1} {header[c]}: {LONG_LINE_CHARS} chars appended")
    if kind == "quote":
        r, c = rng.choice(rows), rng.randrange(width)
        fields = lines[r].split(",")
        fields[c] = f'"{fields[c]}"'
        lines[r] = ",".join(fields)
        return Mutation("\n".join(lines).encode(), f"line {r + 1} {header[c]} quoted", preserving=True)
    if kind == "blanks":
        r = rng.choice(rows)
        lines[r] = ",".join(f" {f}\t" for f in lines[r].split(","))
        return Mutation("\n".join(lines).encode(), f"blanks around the fields of line {r + 1}", preserving=True)
    if kind == "drop-field":
        r = rng.choice(rows)
        fields = lines[r].split(",")
        del fields[rng.randrange(width)]
        lines[r] = ",".join(fields)
        return Mutation("\n".join(lines).encode(), f"one field fewer on line {r + 1}")
    if kind == "extra-field":
        r = rng.choice(rows)
        lines[r] += "," + rng.choice(("", "1", "x"))
        return Mutation("\n".join(lines).encode(), f"one field more on line {r + 1}")
    if kind == "repeat-row":
        r = rng.choice(rows)
        lines.insert(rng.choice(rows) + 1, lines[r])
        return Mutation("\n".join(lines).encode(), f"line {r + 1} repeated")
    if kind == "repeat-id":
        r, s = rng.choice(rows), rng.choice(rows)
        c = rng.randrange(min(2, width))
        fields, other = lines[r].split(","), lines[s].split(",")
        fields[c] = other[c]
        lines[r] = ",".join(fields)
        return Mutation("\n".join(lines).encode(), f"line {r + 1} {header[c]} set to that of line {s + 1}")
    if kind == "reorder":
        order = list(range(width))
        rng.shuffle(order)
        for i in [h] + rows:
            f = lines[i].split(",")
            lines[i] = ",".join(f[j] for j in order)
        return Mutation("\n".join(lines).encode(), f"columns reordered {order}", preserving=True)
    if kind == "drop-column":
        c = rng.randrange(width)
        for i in [h] + rows:
            f = lines[i].split(",")
            del f[c]
            lines[i] = ",".join(f)
        return Mutation("\n".join(lines).encode(), f"column {header[c]} removed")
    if kind == "extra-column":
        name = rng.choice(("extra", "Image", "sigma_px", "x", "camera", "exposure", "time_s", ""))
        lines[h] += "," + name
        for i in rows:
            lines[i] += "," + rng.choice(("1", "", "a"))
        return Mutation("\n".join(lines).encode(), f"column {name!r} added")
    if kind == "swap-header":
        i, j = rng.sample(range(width), 2)
        header[i], header[j] = header[j], header[i]
        lines[h] = ",".join(header)
        return Mutation("\n".join(lines).encode(), f"header names {header[j]} and {header[i]} swapped")
    if kind == "rename-column":
        c = rng.randrange(width)
        old = header[c]
        header[c] = rng.choice((old.upper(), old + " ", " " + old, old + "_", "\ufeff" + old))
        lines[h] = ",".join(header)
        return Mutation("\n".join(lines).encode(), f"column {c} renamed {header[c]!r}",
                        preserving=header[c].strip() == old)
    if kind == "repeat-header":
        lines.insert(rng.choice(rows) if rows else h + 1, lines[h])
        return Mutation("\n".join(lines).encode(), "header repeated among the rows")
    if kind == "comments-only":
        return Mutation("\n".join("# " + s for s in lines).encode(), "every line commented out")
    if kind == "no-rows-comment":
        return Mutation("\n".join(lines[:h + 1] + ["# " + lines[i] for i in rows]).encode(), "rows commented out")
    return Mutation("\n".join(lines[:h + 1]).encode() + b"\n", "header only")


# ------------------------------------------------------------------------------------------------------- TOML
_TOML_KEY = re.compile(r"^(\s*)([A-Za-z0-9_]+)(\s*=\s*)(.*)$")


def toml_mutation(rng: random.Random, data: bytes) -> Mutation:
    """A mutation of a TOML file that knows its ``key = value`` lines (one-line values) and table headers."""
    text = data.decode("utf-8")
    lines = text.split("\n")
    keyed = [i for i, s in enumerate(lines) if _TOML_KEY.match(s) and _balanced(_TOML_KEY.match(s).group(4))]
    tables = [i for i, s in enumerate(lines) if s.lstrip().startswith("[")]
    kind = rng.choice(("value", "value", "value", "value", "value", "rename-key", "delete-key", "repeat-key",
                       "unknown-table", "table-kind", "repeat-table", "spaces", "inline-comment", "unknown-key",
                       "delete-table"))
    if kind == "value" and keyed:
        i = rng.choice(keyed)
        m = _TOML_KEY.match(lines[i])
        value = rng.choice(HOSTILE_TOML)
        lines[i] = m.group(1) + m.group(2) + m.group(3) + value
        return Mutation("\n".join(lines).encode(), f"line {i + 1} {m.group(2)} = {value[:40]}")
    if kind == "rename-key" and keyed:
        i = rng.choice(keyed)
        m = _TOML_KEY.match(lines[i])
        name = rng.choice((m.group(2) + "x", m.group(2).upper(), m.group(2)[:-1], "camera", "format"))
        lines[i] = m.group(1) + name + m.group(3) + m.group(4)
        return Mutation("\n".join(lines).encode(), f"line {i + 1} key {m.group(2)} renamed {name}")
    if kind == "delete-key" and keyed:
        i = rng.choice(keyed)
        label = f"line {i + 1} ({lines[i][:40]}) deleted"
        del lines[i]
        return Mutation("\n".join(lines).encode(), label)
    if kind == "repeat-key" and keyed:
        i = rng.choice(keyed)
        lines.insert(i + 1, lines[i])
        return Mutation("\n".join(lines).encode(), f"line {i + 1} repeated")
    if kind == "unknown-key" and tables:
        i = rng.choice(tables)
        lines.insert(i + 1, rng.choice(("unknown = 1", "k4 = 0.0", "focal = 1000.0", "sigma = [1, 2, 3]")))
        return Mutation("\n".join(lines).encode(), f"unknown key after line {i + 1}")
    if kind == "unknown-table":
        at = rng.choice(tables + [len(lines)]) if tables else len(lines)
        lines.insert(at, rng.choice(("[unknown]", "[[points]]", "[camera.mount]", "[frame.sub]", "[truth]")))
        return Mutation("\n".join(lines).encode(), f"a table inserted at line {at + 1}")
    if kind == "table-kind" and tables:
        i = rng.choice(tables)
        s = lines[i].strip()
        lines[i] = s[1:-1] if s.startswith("[[") else "[" + s + "]"
        return Mutation("\n".join(lines).encode(), f"line {i + 1} table {s} -> {lines[i]}")
    if kind == "repeat-table" and tables:
        i = rng.choice(tables)
        lines.append(lines[i])
        return Mutation("\n".join(lines).encode(), f"table of line {i + 1} repeated at the end")
    if kind == "delete-table" and tables:
        i = rng.choice(tables)
        j = next((t for t in tables if t > i), len(lines))
        label = f"table {lines[i].strip()} (lines {i + 1}-{j}) deleted"
        del lines[i:j]
        return Mutation("\n".join(lines).encode(), label)
    if kind == "spaces" and keyed:
        i = rng.choice(keyed)
        m = _TOML_KEY.match(lines[i])
        lines[i] = "  " + m.group(2) + "   =\t" + m.group(4) + "   "
        return Mutation("\n".join(lines).encode(), f"blanks around line {i + 1}", preserving=True)
    if keyed:
        i = rng.choice(keyed)
        lines[i] += "   # " + rng.choice(("note", "[x]", '"', "= 1", "é"))
        return Mutation("\n".join(lines).encode(), f"comment after the value of line {i + 1}", preserving=True)
    return Mutation(data, "unchanged", preserving=True)


def _balanced(value: str) -> bool:
    return value.count("[") == value.count("]") and value.count("{") == value.count("}")


# ------------------------------------------------------------------------------------------------------- JSON
def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, prefix + (i,))


_MARK = "\u0000MARK\u0000"


def json_mutation(rng: random.Random, data: bytes, core: tuple[str, ...] = ()) -> Mutation:
    """A mutation of a JSON object that knows its structure; ``core`` keys are chosen more often."""
    obj = json.loads(data)
    kind = rng.choice(("value", "value", "value", "value", "delete", "repeat", "reorder", "indent", "top-level"))
    if kind == "value":
        paths = [p for p in _paths(obj) if p]
        favoured = [p for p in paths if p[0] in core]
        path = rng.choice(favoured if favoured and rng.random() < 0.8 else paths)
        value = rng.choice(HOSTILE_JSON)
        target = obj
        for k in path[:-1]:
            target = target[k]
        target[path[-1]] = _MARK
        text = json.dumps(obj, indent=2).replace(json.dumps(_MARK), value, 1)
        return Mutation(text.encode(), f"{'.'.join(map(str, path))} = {value[:40]}")
    if kind == "delete":
        key = rng.choice(list(obj))
        del obj[key]
        return Mutation(json.dumps(obj, indent=2).encode(), f"key {key!r} deleted")
    if kind == "repeat":
        key = rng.choice(list(obj))
        text = json.dumps(obj, indent=2)
        value = rng.choice(HOSTILE_JSON[:30])
        text = text.replace("{", "{" + f"\n  {json.dumps(key)}: {value},", 1) if rng.random() < 0.5 else \
            text[:text.rindex("}")] + f",\n  {json.dumps(key)}: {value}\n}}"
        return Mutation(text.encode(), f"key {key!r} repeated with {value[:40]}")
    if kind == "reorder":
        items = list(obj.items())
        rng.shuffle(items)
        return Mutation(json.dumps(dict(items)).encode(), "keys reordered, no indent", preserving=True)
    if kind == "indent":
        return Mutation(json.dumps(obj, indent=rng.choice((None, 0, 1, 4, "\t"))).encode(), "re-indented",
                        preserving=True)
    value = rng.choice(("[]", "[{}]", "1", '"calibration"', "null", json.dumps([obj])))
    return Mutation(value.encode(), f"top-level value {value[:40]}")


# --------------------------------------------------------------------------------------------------- records
def record_mutation(rng: random.Random, data: bytes, skip_lines: int = 0) -> Mutation:
    """A mutation of a whitespace-separated record file (DEM grid, Borea files); the first ``skip_lines``
    non-empty lines (a header) are left alone by the token mutations half of the time."""
    text = data.decode("utf-8")
    lines = text.split("\n")
    filled = [i for i, s in enumerate(lines) if s.split()]
    body = filled[skip_lines:] if skip_lines and rng.random() < 0.5 and len(filled) > skip_lines else filled
    kind = rng.choice(("token", "token", "token", "token", "drop-token", "extra-token", "repeat-record",
                       "tabs", "case"))
    if not body:
        return Mutation(data, "unchanged", preserving=True)
    i = rng.choice(body)
    tokens = lines[i].split()
    if kind == "token":
        j = rng.randrange(len(tokens))
        value = rng.choice(HOSTILE_TOKENS)
        tokens[j] = value
        lines[i] = " ".join(tokens)
        return Mutation("\n".join(lines).encode(), f"line {i + 1} token {j} = {value[:40]!r}")
    if kind == "drop-token":
        j = rng.randrange(len(tokens))
        del tokens[j]
        lines[i] = " ".join(tokens)
        return Mutation("\n".join(lines).encode(), f"line {i + 1} token {j} dropped")
    if kind == "extra-token":
        lines[i] += " " + rng.choice(HOSTILE_TOKENS[:20]) + " 1"
        return Mutation("\n".join(lines).encode(), f"tokens appended to line {i + 1}")
    if kind == "repeat-record":
        lines.insert(i, lines[i])
        return Mutation("\n".join(lines).encode(), f"line {i + 1} repeated")
    if kind == "tabs":
        lines[i] = "\t" + "\t \t".join(tokens) + " \t"
        return Mutation("\n".join(lines).encode(), f"tabs in line {i + 1}", preserving=True)
    lines[i] = lines[i].upper() if rng.random() < 0.5 else lines[i].lower()
    return Mutation("\n".join(lines).encode(), f"line {i + 1} case changed")
