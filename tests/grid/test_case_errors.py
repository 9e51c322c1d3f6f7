"""Bad case files stop before any work, naming the file, table, row, field and value."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from wadc.grid import CaseError, load_case
from wadc.grid._case import DATA_DIR


@pytest.fixture
def case_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "bad39"
    shutil.copytree(DATA_DIR / "ieee39", dst)
    return dst


def _replace(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_unknown_bus_in_branch(case_copy):
    _replace(case_copy / "branches.csv", "\n16,17,", "\n16,97,")
    with pytest.raises(CaseError, match=r"branches: row \d+: field to_bus: unknown bus 97"):
        load_case(case_copy)


def test_zero_reactance(case_copy):
    _replace(case_copy / "branches.csv", "\n16,17,0.0007,0.0089,", "\n16,17,0.0007,0,")
    with pytest.raises(CaseError, match=r"branches: row \d+: field x_pu: value 0.0"):
        load_case(case_copy)


def test_negative_reactance_in_machine_table(case_copy):
    _replace(
        case_copy / "machines.csv",
        "G5,100,26.0,0,0,0.054,0.67,0.62,0.132",
        "G5,100,26.0,0,0,0.054,0.67,0.62,-0.132",
    )
    with pytest.raises(
        CaseError, match=r"machines.csv: table machines: row 5 \(G5\): field xd1_pu: value -0.132"
    ):
        load_case(case_copy)


def test_missing_field_value(case_copy):
    _replace(case_copy / "exciters.csv", "G5,0.01,40.0,", "G5,0.01,,")
    with pytest.raises(
        CaseError, match=r"exciters.csv: table exciters: row 4: field ka: missing value"
    ):
        load_case(case_copy)


def test_non_numeric_value(case_copy):
    _replace(case_copy / "machines.csv", "G2,100,30.3,", "G2,100,30.3s,")
    with pytest.raises(CaseError, match=r"row 2: field h_s: value '30.3s' is not a finite float"):
        load_case(case_copy)


def test_unknown_column_is_a_units_or_schema_error(case_copy):
    _replace(case_copy / "machines.csv", "name,mbase_mva,h_s,", "name,mbase_mva,h_MWs,")
    with pytest.raises(CaseError, match=r"table machines: unknown field\(s\) h_MWs"):
        load_case(case_copy)


def test_unknown_record_reference(case_copy):
    _replace(case_copy / "generators.csv", "two-axis,G5,G5,G5", "two-axis,G5,G5,G55")
    with pytest.raises(CaseError, match=r"generators: row 5: field pss: no record named 'G55'"):
        load_case(case_copy)


def test_bad_machine_model(case_copy):
    _replace(case_copy / "generators.csv", "two-axis,G5,G5,G5", "sixth-order,G5,G5,G5")
    with pytest.raises(CaseError, match=r"field model: value 'sixth-order'"):
        load_case(case_copy)


def test_no_such_case():
    with pytest.raises(CaseError, match="no built-in case of that name"):
        load_case("ieee9999")


def test_matpower_file_case(tmp_path):
    pypower = pytest.importorskip("pypower.case9")
    c = pypower.case9()
    rows = lambda a: ";\n".join(" ".join(f"{v:.10g}" for v in r) for r in a)  # noqa: E731
    text = (
        "function mpc = case9\nmpc.version = '2';\nmpc.baseMVA = 100;\n"
        f"mpc.bus = [\n{rows(c['bus'])};\n];\nmpc.gen = [\n{rows(c['gen'])};\n];\n"
        f"mpc.branch = [\n{rows(c['branch'])};\n];\n"
    )
    path = tmp_path / "case9.m"
    path.write_text(text)
    case = load_case(path)
    assert case.network.n_bus == 9 and len(case.generators) == 3
    from wadc.grid import DynamicModel

    model = DynamicModel(case)
    import numpy as np

    assert np.max(np.abs(model.f(model.x0))) < 1e-8
