"""Communication robustness: linear delay prediction, nonlinear sweep, delay-aware design."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

from tests.small_design import SMALL_DESIGN
from wadc.study._comm import (
    closed_loop_eigs_with_delay,
    controller_statespace,
    crossing,
    linear_delay_sweep,
    nonlinear_delay_sweep,
)

ROOT = Path(__file__).resolve().parents[2]
C1 = ROOT / "controllers" / "C1.json"
BUS16 = ROOT / "scenarios" / "bus16_fault.toml"

SMALL = SMALL_DESIGN


@pytest.fixture(scope="module")
def small_lin():
    from wadc.design import build_case, design_from_dict
    from wadc.grid import DynamicModel, linearize, modal_analysis

    model = DynamicModel(build_case(design_from_dict(SMALL)))
    lin = linearize(model)
    return lin, modal_analysis(lin.A, model, [list(g) for g in lin.groups])


def _simple_controller(lin):
    """A first-order lead on one line flow to two mechanical-torque inputs."""
    meas = next(n for n in lin.output_names if n.startswith("P_"))
    k = control.ss([[-5.0]], [[5.0]], [[-0.5], [0.3]], [[0.2], [-0.1]])
    return control.ss(k.A, k.B, k.C, k.D, inputs=[meas], outputs=["tm_G4", "tm_G9"])


def test_linear_prediction_with_zero_delay_is_the_closed_loop(small_lin):
    from wadc.design import closed_loop_matrices

    lin, _modal = small_lin
    K = _simple_controller(lin)
    ev0 = np.sort_complex(closed_loop_eigs_with_delay(lin, K, 0.0, 0.0))
    ref = np.linalg.eigvals(
        closed_loop_matrices(lin, K, list(K.output_labels), list(K.input_labels))
    )
    np.testing.assert_allclose(ev0, np.sort_complex(ref), atol=1e-9)
    # a tiny delay moves the eigenvalues only a little (plus the far-away Pade poles)
    ev1 = closed_loop_eigs_with_delay(lin, K, 1e-4, 1e-4, order=2)
    near = [ev1[np.argmin(np.abs(ev1 - z))] for z in ev0]
    np.testing.assert_allclose(near, ev0, atol=2e-3)


def test_full_model_zero_delay_matches_design_verification():
    from wadc.study._comm import linear_model

    doc = json.loads(C1.read_text())
    lin, _model, modal = linear_model("ieee39")
    rows = linear_delay_sweep(lin, modal, controller_statespace(doc), [0.0], order=2)
    closed = min(m["closed"] for m in doc["metadata"]["interarea_damping"])
    assert rows[0]["min_interarea_damping"] == pytest.approx(closed, abs=2e-3)


def test_linear_damping_falls_with_delay(small_lin):
    lin, modal = small_lin
    K = _simple_controller(lin)
    d = [r["damping"] for r in linear_delay_sweep(lin, modal, K, [0, 0.1, 0.2, 0.3, 0.4])]
    assert all(b <= a + 2e-3 for a, b in zip(d, d[1:], strict=False))


def test_nonlinear_damping_vs_delay_monotone_ish():
    """C1 on a 9 s bus-16 fault: the dominant-mode damping falls as the loop delay grows."""
    doc = json.loads(C1.read_text())
    out = nonlinear_delay_sweep(BUS16, {"C1": doc}, [0.0, 0.2, 0.4], t_end_s=9.0, workers=1)
    d = [r["damping"] for r in out["delay"]["C1"]]
    assert d[0] > d[1] > d[2] - 0.005
    assert out["latency_zero_delay_s"] == pytest.approx(1 / 60, abs=1e-6)


def test_crossing():
    assert crossing([0, 1, 2], [0.3, 0.1, -0.1], 0.0) == pytest.approx(1.5)
    assert crossing([0, 1], [0.3, 0.2], 0.0) is None
    assert crossing([0, 1], [-0.1, 0.2], 0.0) == 0.0
    assert crossing([0, 1, 2], [0.3, 0.2, 0.0], [0.1, 0.1, 0.1]) == pytest.approx(1.5)


@pytest.mark.slow
@pytest.mark.xfail(
    reason="small classical plant: the 500 ms delay-aware design fails the pipeline's own "
    "verification without delay (full model unstable), shorter delays put the Pade poles "
    "outside Re > -8; the full 39-bus C1_delay (150 ms, beta 30) shows the benefit instead",
    strict=False,
)
def test_delay_aware_design_keeps_more_damping_at_its_delay(tmp_path):
    """Classical 20-state model: designed with 500 ms in the plant vs without, same spec.

    (500 ms keeps the Pade poles, (-3 +- 1.7j)/tau, inside the spec's Re > -8 region.)
    """
    from wadc.design import design_from_dict
    from wadc.design._delay_design import DelaySpec, run_delay_design

    tau = 0.5
    damp = {}
    for label, d in (("unaware", 0.0), ("aware", tau)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = run_delay_design(
                design_from_dict(SMALL),
                DelaySpec(d, 2, "outputs"),
                tmp_path / label,
                controller_path=str(tmp_path / f"{label}.json"),
                plots=False,
                quiet=True,
            )
        ev = closed_loop_eigs_with_delay(res.lin, res.controller, tau, 0.0, order=2)
        inter = res.modal.interarea()
        damp[label] = min(
            float(-z.real / abs(z))
            for z in (ev[np.argmin(np.abs(ev - m.eigenvalue))] for m in inter)
        )
        meta = json.loads((tmp_path / f"{label}.json").read_text())["metadata"]
        assert meta["design_delay"]["delay_s"] == d
    assert damp["aware"] > damp["unaware"]
