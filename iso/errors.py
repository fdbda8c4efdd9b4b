"""The error hierarchy of iso.

Two families, so that callers (and the CLI's exit codes) can tell a user's mistake from a failure of ours:

* :class:`InputError` -- the input is wrong (a file, a value, an argument). It names where: file, line, column.
* :class:`NumericalError` -- the input was accepted but the computation failed (no convergence, singular system).
* :class:`MisfitError` -- the computation converged, but its sigma0 says the declared sigmas cannot describe the
  data; the result is refused (not written where a production flight would apply it) unless the user accepts it.
"""

from __future__ import annotations

from pathlib import Path

#: A value quoted in a message is cut to this many characters (a 1 MB field must not become a 1 MB message).
MAX_SHOWN_CHARS = 80
#: An InputError's message is cut to this many characters, the rest replaced by a note of how much was cut.
MAX_MESSAGE_CHARS = 2000


def shown(value, limit: int = MAX_SHOWN_CHARS) -> str:
    """``repr(value)`` for an error message, cut to ``limit`` characters with the length of what was cut."""
    try:
        text = repr(value)
    except ValueError:  # an int too large for its decimal text (sys.get_int_max_str_digits)
        text = f"<an integer of about {value.bit_length() * 0.30103:.0f} digits>"
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text) - limit} more characters)"


class IsoError(Exception):
    """Base class of every error iso raises on purpose."""


class InputError(IsoError, ValueError):
    """Bad input: a malformed file, an impossible value, an unknown key.

    ``file``, ``line`` (1-based, as an editor counts) and ``column`` (a column name, a key path for TOML, or a
    command-line option such as ``--out``, shown as ``option '--out'``) say where; any of them may be None when it does not apply. ``str(err)`` gives one line: ``file:line: column: msg``;
    a message longer than :data:`MAX_MESSAGE_CHARS` is cut (values in messages go through :func:`shown`).
    """

    def __init__(self, message: str, *, file: str | Path | None = None, line: int | None = None,
                 column: str | None = None):
        if len(message) > MAX_MESSAGE_CHARS:
            message = f"{message[:MAX_MESSAGE_CHARS]}... ({len(message) - MAX_MESSAGE_CHARS} more characters)"
        self.message = message
        self.file = None if file is None else str(file)
        self.line = line
        self.column = column
        super().__init__(self._format())

    def _format(self) -> str:
        where = ""
        if self.file is not None:
            where = self.file
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        if self.column is not None:
            column = self.column if len(self.column) <= MAX_SHOWN_CHARS else (
                f"{self.column[:MAX_SHOWN_CHARS]}... ({len(self.column) - MAX_SHOWN_CHARS} more characters)")
            what = "option" if column.startswith("--") else "column"  # a command-line option is no column
            where += f"{what} '{column}': "
        return where + self.message


class NumericalError(IsoError, RuntimeError):
    """A computation failed on accepted input: singular system, no convergence, degenerate geometry."""


class MisfitError(IsoError, RuntimeError):
    """A converged solution whose sigma0 is far from 1: the residuals are many times what the declared sigmas allow
    (wrong sigmas, an undeclared bias, blunders). The command refuses to write the calibration or the EO and says
    which factor type carries the misfit; the user may accept it (``--accept-misfit``). Exit code 1, not 2: the
    files are readable, their numbers do not fit together."""


def first_failing(n: int, attempt, error: "InputError"):
    """-> (index, error) of a row that makes ``attempt(slice)`` raise an InputError, found by bisection (for a
    message that names the row when a vectorised step over all ``n`` rows failed with ``error``): the halves that
    pass are skipped, and the row is tried alone for its own error (``error`` if alone it passes)."""
    lo, hi = 0, n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            attempt(slice(lo, mid))
            lo = mid
        except InputError:
            hi = mid
    try:
        attempt(slice(lo, lo + 1))
    except InputError as one:
        error = one
    return lo, error
