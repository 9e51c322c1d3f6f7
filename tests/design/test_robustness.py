"""Robustness sweep: operating points (line outages, transfers) and the damping table."""

from __future__ import annotations

import control
import numpy as np

from wadc.design import (
    InputSignal,
    OutputChannel,
    design_from_dict,
    from_statespace,
    heavily_loaded_lines,
    operating_points,
    robustness_sweep,
    write_controller,
)
from wadc.design._pipeline import build_case


def test_operating_points_and_zero_controller(tmp_path):
    spec = design_from_dict(
        {"name": "Z", "robustness": {"n_outages": 2, "transfers_mw": [-100.0, 100.0]}}
    )
    case = build_case(spec)
    lines = heavily_loaded_lines(case, 2)
    assert len(lines) == 2 and all(n in case.network.branch_names() for n in lines)
    pts = operating_points(spec, case)
    assert [p.kind for p in pts] == ["nominal", "outage", "outage", "transfer", "transfer"]
    # a zero controller: closed loop = open loop
    K = control.ss(
        -np.eye(1), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
        inputs=["P_16_17"], outputs=["vref_G3"], states=["xk1"],
    )  # fmt: skip
    cs = from_statespace(
        K, name="Z", case="ieee39",
        inputs=[InputSignal("P_16_17", "pu", 100.0, 0.0)],
        outputs=[OutputChannel("G3", "vref_G3", "pu", -0.1, 0.1)],
    )  # fmt: skip
    path = write_controller(tmp_path / "Z.json", cs)
    rows = robustness_sweep(spec, path, tmp_path, progress=False)
    assert len(rows) == len(pts)
    for r in rows:
        assert "error" not in r, r
        assert len(r["modes"]) >= 2
        for m in r["modes"]:
            assert abs(m["open"]["damping"] - m["closed"]["damping"]) < 1e-6
    assert (tmp_path / "robustness_Z.txt").exists()
    nominal = rows[0]["modes"]
    assert abs(nominal[0]["open"]["freq_hz"] - 0.656) < 0.01
