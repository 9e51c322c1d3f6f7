"""Tuning of a controller by nonlinear simulation (wadc.study._tuning)."""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest

from wadc.study._tuning import score, transform_controller, tune, write_tuning_report

ROOT = Path(__file__).resolve().parents[2]
C1 = ROOT / "controllers" / "C1.json"
BUS16 = ROOT / "scenarios" / "bus16_fault.toml"


def _tf(doc, s):
    A, B, C, D = (np.asarray(doc[m], float) for m in "ABCD")
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def test_transform_gain_and_time_scale():
    doc = json.loads(C1.read_text())
    out = transform_controller(doc, k=2.0, a=3.0)
    s = 1j * 4.2
    np.testing.assert_allclose(_tf(out, s), 2.0 * _tf(doc, s / 3.0), rtol=1e-10)
    same = transform_controller(doc)
    np.testing.assert_allclose(_tf(same, s), _tf(doc, s))


def test_washout_blocks_dc_and_passes_high_frequency():
    doc = json.loads(C1.read_text())
    out = transform_controller(doc, washout_hz=0.05)
    assert len(out["states"]) == len(doc["states"]) + len(doc["inputs"])
    assert np.max(np.abs(_tf(out, 1e-9))) < 1e-6
    w = 2 * np.pi * 5.0
    np.testing.assert_allclose(_tf(out, 1j * w), _tf(doc, 1j * w), rtol=0.02)
    sys = control.ss(*(np.asarray(out[m]) for m in "ABCD"))
    assert np.all(np.linalg.eigvals(np.asarray(sys.A)).real < 0)


def test_score_counts_worst_run():
    runs = [
        {"damping": 0.1, "worst_mode": {"damping": 0.05}, "saturation_time_s": 1, "t_run_s": 10},
        {"damping": 0.2, "worst_mode": None, "saturation_time_s": 0, "t_run_s": 10},
    ]
    assert score(runs) == pytest.approx(-0.05)
    assert score(runs, metric="dominant") == pytest.approx(-0.1)
    assert score(runs, sat_weight=1.0, metric="dominant") == pytest.approx(-0.1 + 0.05)
    assert score([{"error": "boom"}]) == 1.0


def test_tuning_small_case_improves_or_keeps_and_round_trips(tmp_path):
    """2-parameter search, 2x2 grid + 4 Nelder-Mead evaluations on a 7 s bus-16 fault."""
    from wadc.design import read_controller
    from wadc_ros._controller import load_controller_file

    doc = json.loads(C1.read_text())
    res = tune(doc, [BUS16], params=("k", "a"), grid=2, max_evals=4, workers=1, t_end_s=7.0)
    assert res.objective_after <= res.objective_before
    assert res.worst("after") >= res.worst("before") - 1e-12
    assert len(res.history) >= 4
    meta = res.controller["metadata"]["tuning"]
    assert set(meta["parameters"]) <= {"k", "a"}
    assert meta["scenarios"] == [str(BUS16)]
    path = tmp_path / "C1_tuned.json"
    path.write_text(json.dumps(res.controller))
    spec = read_controller(path)
    ros = load_controller_file(path, expected_case="ieee39")
    np.testing.assert_array_equal(np.asarray(spec.A), ros.A)
    assert ros.name == "C1_tuned"
    assert ros.metadata["tuning"]["tuned_from"] == "C1"
    files = write_tuning_report(res, tmp_path / "rep")
    assert "bus16_fault" in files["markdown"].read_text()
    assert json.loads(files["json"].read_text())["params"] == res.params
