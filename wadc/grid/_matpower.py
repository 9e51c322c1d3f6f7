"""Reader for MATPOWER case files (``.m``, case format version 2).

Only the static network is read: ``mpc.baseMVA``, ``mpc.bus``, ``mpc.gen`` and ``mpc.branch``.
Other fields (``mpc.gencost``, ``mpc.bus_name``, ``mpc.areas``, ...) are skipped. The file is
parsed as text, never executed: matrices must be written out as numbers, with ``;`` or newlines
between rows and blanks or commas between columns, ``%`` comments and ``...`` continuations.
"""

from __future__ import annotations

import bisect
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wadc.grid._errors import CaseError

__all__ = ["MatpowerCase", "read_matpower"]

#: Fewest columns MATPOWER itself requires in each matrix (``caseformat``).
MIN_COLUMNS = {"bus": 13, "gen": 10, "branch": 11}

_ASSIGN = re.compile(r"(?<![\w.])mpc\s*\.\s*([A-Za-z_]\w*)\s*([=(])")
_NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[Ii]nf|NaN|nan)")
_ROW = re.compile(r"[^;\n]+")
_TOKEN_SPLIT = re.compile(r"[\s,]+")
_STRING_OPENERS = set("=[{(,;")


@dataclass(frozen=True, eq=False)
class MatpowerCase:
    """The network part of a MATPOWER case, as read from a ``.m`` file.

    Attributes
    ----------
    base_mva : float
        System MVA base (``mpc.baseMVA``).
    bus : numpy.ndarray
        Bus matrix, shape (n_bus, >= 13), MATPOWER column order, read-only.
    gen : numpy.ndarray
        Generator matrix, shape (n_gen, >= 10), MATPOWER column order, read-only.
    branch : numpy.ndarray
        Branch matrix, shape (n_branch, >= 11), MATPOWER column order, read-only.
    path : pathlib.Path
        The file the case was read from.
    """

    base_mva: float
    bus: np.ndarray
    gen: np.ndarray
    branch: np.ndarray
    path: Path


def read_matpower(path: str | os.PathLike[str]) -> MatpowerCase:
    """Read a MATPOWER version-2 case file.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.m`` file, e.g. MATPOWER's ``data/case39.m``.

    Returns
    -------
    MatpowerCase
        Base MVA and the bus, gen and branch matrices as float arrays.

    Raises
    ------
    CaseError
        If the file cannot be read, a required field (``mpc.baseMVA``, ``mpc.bus``, ``mpc.gen``,
        ``mpc.branch``) is missing, a matrix row is ragged, too short or holds a value that is not
        a number. The message names the file, the field, the row (and its line) and the value.

    Examples
    --------
    >>> case = read_matpower("case39.m")  # doctest: +SKIP
    >>> case.bus.shape
    (39, 13)
    """
    p = Path(path)
    try:
        raw = p.read_text(encoding="utf-8", errors="strict")
    except OSError as exc:
        raise CaseError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise CaseError(f"{p}: not a text file: {exc.reason} at byte {exc.start}") from exc

    text, line_starts, line_numbers = _clean(raw)

    def line_at(offset: int) -> int:
        return line_numbers[bisect.bisect_right(line_starts, offset) - 1]

    scalars: dict[str, tuple[str, int]] = {}
    matrices: dict[str, np.ndarray] = {}
    pos = 0
    while (m := _ASSIGN.search(text, pos)) is not None:
        field, op = m.group(1), m.group(2)
        where = f"{p}: mpc.{field} (line {line_at(m.start())})"
        if op == "(":
            if field in MIN_COLUMNS or field == "baseMVA":
                raise CaseError(f"{where}: indexed assignment is not supported")
            pos = m.end()
            continue
        start = _skip_blanks(text, m.end())
        opener = text[start : start + 1]
        if opener in ("[", "{"):
            closer = "]" if opener == "[" else "}"
            end = text.find(closer, start + 1)
            if end < 0:
                raise CaseError(f"{where}: no closing {closer!r}")
            if opener == "[":
                matrices[field] = _parse_matrix(p, field, text[start + 1 : end], start + 1, line_at)
            pos = end + 1
        else:
            end = len(text)
            for stop in (";", "\n"):
                k = text.find(stop, start)
                if 0 <= k < end:
                    end = k
            scalars[field] = (text[start:end].strip(), line_at(start))
            pos = end

    if "version" in scalars:
        value, line = scalars["version"]
        if value.strip("'\"") != "2":
            raise CaseError(
                f"{p}: mpc.version (line {line}): value {value!r}: only MATPOWER case format "
                "version 2 is supported"
            )
    base_mva = _base_mva(p, scalars)
    arrays = []
    for field, ncol in MIN_COLUMNS.items():
        if field not in matrices:
            raise CaseError(f"{p}: mpc.{field}: missing (not a MATPOWER version-2 case file?)")
        a = matrices[field]
        if a.shape[0] == 0:
            raise CaseError(f"{p}: mpc.{field}: the matrix has no rows")
        if a.shape[1] < ncol:
            raise CaseError(
                f"{p}: mpc.{field} row 1: has {a.shape[1]} columns, at least {ncol} are needed"
            )
        a.setflags(write=False)
        arrays.append(a)
    return MatpowerCase(base_mva, arrays[0], arrays[1], arrays[2], p)


def _clean(raw: str) -> tuple[str, list[int], list[int]]:
    """Strip comments and join continuations, keeping a map back to the file's line numbers.

    Returns the cleaned text, the offset at which each cleaned line starts, and the (1-based)
    file line number of each cleaned line.
    """
    lines: list[str] = []
    numbers: list[int] = []
    joining = False
    for number, line in enumerate(raw.splitlines(), start=1):
        code, continued = _strip_comment(line)
        if joining:
            lines[-1] += " " + code
        else:
            lines.append(code)
            numbers.append(number)
        joining = continued
    starts = []
    offset = 0
    for line in lines:
        starts.append(offset)
        offset += len(line) + 1
    return "\n".join(lines), starts, numbers


def _strip_comment(line: str) -> tuple[str, bool]:
    """Remove a ``%`` comment or ``...`` continuation outside quotes; report a continuation."""
    quote = ""
    prev = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"" and (ch == '"' or not prev or prev in _STRING_OPENERS or prev.isspace()):
            quote = ch
        elif ch == "%":
            return line[:i], False
        elif line.startswith("...", i):
            return line[:i], True
        prev = ch
    return line, False


def _skip_blanks(text: str, pos: int) -> int:
    while pos < len(text) and text[pos] in " \t\r\n":
        pos += 1
    return pos


def _parse_matrix(
    path: Path, field: str, body: str, offset: int, line_at: Callable[[int], int]
) -> np.ndarray:
    """Parse the inside of ``[ ... ]`` into a float matrix, row by row."""
    rows: list[list[float]] = []
    first_len = 0
    for seg in _ROW.finditer(body):
        cells = seg.group().strip()
        if not cells:
            continue
        row_no = len(rows) + 1
        where = f"{path}: mpc.{field} row {row_no} (line {line_at(offset + seg.start())})"
        tokens = [tok for tok in _TOKEN_SPLIT.split(cells) if tok]  # a trailing comma is legal
        values = []
        for col_no, tok in enumerate(tokens, start=1):
            if _NUMBER.fullmatch(tok) is None:
                raise CaseError(f"{where}, column {col_no}: value {tok!r} is not a number")
            values.append(float(tok))
        if rows and len(values) != first_len:
            raise CaseError(
                f"{where}: has {len(values)} columns, row 1 has {first_len}: value {cells!r}"
            )
        if not rows:
            first_len = len(values)
        rows.append(values)
    if not rows:
        return np.zeros((0, 0))
    return np.array(rows, dtype=float)


def _base_mva(path: Path, scalars: dict[str, tuple[str, int]]) -> float:
    if "baseMVA" not in scalars:
        raise CaseError(f"{path}: mpc.baseMVA: missing (not a MATPOWER version-2 case file?)")
    value, line = scalars["baseMVA"]
    where = f"{path}: mpc.baseMVA (line {line})"
    if _NUMBER.fullmatch(value) is None:
        raise CaseError(f"{where}: value {value!r} is not a number")
    base = float(value)
    if not (np.isfinite(base) and base > 0):
        raise CaseError(f"{where}: value {value!r} must be a positive finite number")
    return base
