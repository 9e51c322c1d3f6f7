"""Tests of the MATPOWER ``.m`` reader against PYPOWER's copies of the same cases."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wadc.grid._errors import CaseError
from wadc.grid._matpower import MatpowerCase, read_matpower

pypower = pytest.importorskip("pypower")
from pypower.case9 import case9  # noqa: E402
from pypower.case39 import case39  # noqa: E402

# The WSCC 9-bus case (MATPOWER case9) written by hand in MATPOWER's version-2 format, with the
# features real case files use: a function line, %-comments (also after data and inside
# matrices), tabs, commas, a trailing ';' after the last row, a '...' continuation, a cell
# array of names with a '%' inside a string, and an OPF gencost block.
CASE9_M = """\
function mpc = case9
%CASE9    Power flow data for 9 bus, 3 generator case.
%   Please see CASEFORMAT for details on the case file format.

%% MATPOWER Case Format : Version 2
mpc.version = '2';

%%-----  Power Flow Data  -----%%
%% system MVA base
mpc.baseMVA = 100;   % MVA

%% bus data
%\tbus_i\ttype\tPd\tQd\tGs\tBs\tarea\tVm\tVa\tbaseKV\tzone\tVmax\tVmin
mpc.bus = [
\t1\t3\t0\t0\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t2\t2\t0\t0\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t3\t2\t0\t0\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t4\t1\t0\t0\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t5\t1\t90\t30\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t6\t1\t0\t0\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t7\t1\t100\t35\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t8\t1\t0\t0\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t9\t1\t125\t50\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
];

%% generator data (first ten columns only)
%\tbus\tPg\tQg\tQmax\tQmin\tVg\tmBase\tstatus\tPmax\tPmin
mpc.gen = [
\t1, 0,   0, 300, -300, 1, 100, 1, 250, 10;   % slack
\t2, 163, 0, 300, -300, 1, 100, 1, ...
\t   300, 10;
\t3, 85,  0, 300, -300, 1, 100, 1, 270, 10
];

%% branch data
%\tfbus\ttbus\tr\tx\tb\trateA\trateB\trateC\tratio\tangle\tstatus\tangmin\tangmax
mpc.branch = [
\t1\t4\t0\t0.0576\t0\t250\t250\t250\t0\t0\t1\t-360\t360;
\t4\t5\t0.017\t0.092\t0.158\t250\t250\t250\t0\t0\t1\t-360\t360;
\t5\t6\t0.039\t0.17\t0.358\t150\t150\t150\t0\t0\t1\t-360\t360;
\t3\t6\t0\t0.0586\t0\t300\t300\t300\t0\t0\t1\t-360\t360;
\t6\t7\t0.0119\t0.1008\t0.209\t150\t150\t150\t0\t0\t1\t-360\t360;
\t7\t8\t0.0085\t0.072\t0.149\t250\t250\t250\t0\t0\t1\t-360\t360;
\t8\t2\t0\t0.0625\t0\t250\t250\t250\t0\t0\t1\t-360\t360;
\t8\t9\t0.032\t0.161\t0.306\t250\t250\t250\t0\t0\t1\t-360\t360;
\t9\t4\t0.01\t0.085\t0.176\t250\t250\t250\t0\t0\t1\t-360\t360;
];

mpc.bus_name = {
\t'Bus 1 (100% slack)';
\t'Bus 2';
};

%%-----  OPF Data  -----%%
%% generator cost data
mpc.gencost = [
\t2\t1500\t0\t3\t0.11\t5\t150;
\t2\t2000\t0\t3\t0.085\t1.2\t600;
\t2\t3000\t0\t3\t0.1225\t1\t335;
];
"""


def _matrix_text(name: str, a: np.ndarray) -> str:
    rows = "\n".join("\t" + "\t".join(repr(float(v)) for v in row) + ";" for row in a)
    return f"%% {name} data\nmpc.{name} = [\n{rows}\n];\n"


def _write_case39(path: Path) -> dict:
    """Write PYPOWER's case39 as a MATPOWER version-2 file and return the arrays."""
    c = case39()
    text = (
        "function mpc = case39\n%CASE39 written from PYPOWER's arrays for a round-trip test\n"
        "mpc.version = '2';\nmpc.baseMVA = 100;\n\n"
        + _matrix_text("bus", c["bus"])
        + _matrix_text("gen", c["gen"])
        + _matrix_text("branch", c["branch"])
        + _matrix_text("gencost", c["gencost"])
    )
    path.write_text(text)
    return c


def test_case39_round_trip(tmp_path: Path) -> None:
    f = tmp_path / "case39.m"
    c = _write_case39(f)
    case = read_matpower(f)
    assert isinstance(case, MatpowerCase)
    assert case.base_mva == 100.0
    assert case.path == f
    np.testing.assert_array_equal(case.bus, c["bus"])
    np.testing.assert_array_equal(case.gen, c["gen"])
    np.testing.assert_array_equal(case.branch, c["branch"])
    assert case.bus.shape == (39, 13)
    assert case.gen.shape == (10, 21)
    assert case.branch.shape == (46, 13)
    assert case.bus[:, 2].sum() == pytest.approx(6254.23)


def test_handwritten_case9_matches_pypower(tmp_path: Path) -> None:
    f = tmp_path / "case9.m"
    f.write_text(CASE9_M)
    case = read_matpower(str(f))
    c = case9()
    assert case.base_mva == 100.0
    np.testing.assert_array_equal(case.bus, c["bus"])
    np.testing.assert_array_equal(case.gen, c["gen"][:, :10])
    np.testing.assert_array_equal(case.branch, c["branch"])


def test_arrays_are_read_only(tmp_path: Path) -> None:
    f = tmp_path / "case9.m"
    f.write_text(CASE9_M)
    case = read_matpower(f)
    with pytest.raises(ValueError):
        case.bus[0, 0] = 99.0


def _case9_with(tmp_path: Path, old: str, new: str) -> Path:
    assert old in CASE9_M
    f = tmp_path / "broken.m"
    f.write_text(CASE9_M.replace(old, new, 1))
    return f


def test_missing_base_mva(tmp_path: Path) -> None:
    f = _case9_with(tmp_path, "mpc.baseMVA = 100;   % MVA", "")
    with pytest.raises(CaseError, match="mpc.baseMVA") as err:
        read_matpower(f)
    assert "broken.m" in str(err.value)
    assert "missing" in str(err.value)


def test_non_numeric_base_mva(tmp_path: Path) -> None:
    f = _case9_with(tmp_path, "mpc.baseMVA = 100;", "mpc.baseMVA = hundred;")
    with pytest.raises(CaseError, match=r"mpc\.baseMVA \(line 10\).*'hundred'") as err:
        read_matpower(f)
    assert "broken.m" in str(err.value)


def test_ragged_row(tmp_path: Path) -> None:
    # drop the last column (Vmin) of bus row 5
    f = _case9_with(tmp_path, "\t5\t1\t90\t30\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;", "\t5\t1\t90\t30;")
    with pytest.raises(CaseError) as err:
        read_matpower(f)
    msg = str(err.value)
    assert "broken.m" in msg
    assert "mpc.bus row 5" in msg
    assert "(line 19)" in msg
    assert "has 4 columns, row 1 has 13" in msg
    assert "'5\\t1\\t90\\t30'" in msg


def test_non_numeric_value(tmp_path: Path) -> None:
    f = _case9_with(tmp_path, "\t6\t7\t0.0119\t0.1008", "\t6\t7\t0.0119\tx0.1008")
    with pytest.raises(CaseError) as err:
        read_matpower(f)
    msg = str(err.value)
    assert "broken.m" in msg
    assert "mpc.branch row 5" in msg
    assert "column 4" in msg
    assert "'x0.1008'" in msg


def test_continuation_keeps_row_numbers(tmp_path: Path) -> None:
    # gen row 3 comes after a row continued with '...'; the error must name row 3, line 32
    f = _case9_with(tmp_path, "\t3, 85,  0,", "\t3, 85,  O,")
    with pytest.raises(CaseError, match=r"mpc\.gen row 3 \(line 32\), column 3: value 'O'"):
        read_matpower(f)


def test_too_few_columns(tmp_path: Path) -> None:
    text = CASE9_M.replace(", 250, 10;   % slack", ";").replace("...\n\t   300, 10;", ";")
    text = text.replace(", 270, 10\n", "\n")
    f = tmp_path / "short.m"
    f.write_text(text)
    with pytest.raises(CaseError, match=r"short\.m: mpc\.gen row 1: has 8 columns, at least 10"):
        read_matpower(f)


def test_missing_matrix_and_unclosed_bracket(tmp_path: Path) -> None:
    start = CASE9_M.index("mpc.branch = [")
    end = CASE9_M.index("];", start) + 2
    f = tmp_path / "nobranch.m"
    f.write_text(CASE9_M[:start] + CASE9_M[end:])
    with pytest.raises(CaseError, match=r"nobranch\.m: mpc\.branch: missing"):
        read_matpower(f)
    f2 = tmp_path / "open.m"
    head = CASE9_M.index("mpc.bus_name")
    f2.write_text(CASE9_M[:head].rstrip().removesuffix("];") + "\n")
    with pytest.raises(CaseError, match=r"open\.m: mpc\.branch \(line \d+\): no closing '\]'"):
        read_matpower(f2)


def test_version_1_rejected(tmp_path: Path) -> None:
    f = _case9_with(tmp_path, "mpc.version = '2';", "mpc.version = '1';")
    with pytest.raises(CaseError, match=r"mpc\.version \(line 6\).*version 2"):
        read_matpower(f)


def test_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(CaseError, match=r"nothere\.m: cannot read"):
        read_matpower(tmp_path / "nothere.m")
