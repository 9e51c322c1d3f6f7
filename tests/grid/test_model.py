"""The dynamic model is initialised at an equilibrium and its algebra is consistent."""

from __future__ import annotations

import numpy as np
import pytest

from wadc.grid import DynamicModel


@pytest.mark.parametrize(
    "overrides",
    [{}, {"machine_model": "classical"}, {"no_controls": True}, {"machine_model": "two-axis"}],
)
def test_initial_derivatives_vanish(ieee39, overrides):
    model = DynamicModel(ieee39.with_overrides(**overrides))
    assert np.max(np.abs(model.f(model.x0))) < 1e-8
    # Algebraic equations: stator equations and the full (unreduced) network balance.
    assert np.max(np.abs(model.stator_residual(model.x0))) < 1e-10
    assert np.max(np.abs(model.network_residual(model.x0))) < 1e-10


def test_state_counts(model39):
    lay = model39.layout
    # G1 classical (2 states); G2..G10: two-axis (4, G10 without a q-axis circuit: 3),
    # DC1 with transducer (4), TGOV1 (2), PSS (3).
    assert lay.n == 2 + 8 * 13 + 12
    assert lay.names[0] == "delta_G1" and "omega_G10" in lay.names
    assert len(set(lay.names)) == lay.n


def test_generator_powers_match_power_flow(model39):
    alg = model39.algebraic(model39.x0)
    s = alg["v"] * np.conj(alg["i"]) * model39.pf.net.base_mva
    assert np.allclose(s.real, model39.pf.pg, atol=1e-6)
    assert np.allclose(s.imag, model39.pf.qg, atol=1e-6)
