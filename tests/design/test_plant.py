"""The generalized plant of Fig. 2: each channel is the weight times the plant channel."""

from __future__ import annotations

import control
import numpy as np
import pytest

from wadc.design import (
    DesignPlantError,
    Weight,
    cone,
    generalized_plant,
    half_plane,
    left_bound,
    reduce_design_model,
    remove_marginal_modes,
    weight_from_dict,
)


def _design_model(seed: int = 0, n: int = 8, n_u: int = 2, n_y: int = 2, n_r: int = 2):
    rng = np.random.default_rng(seed)
    # Lightly damped oscillatory modes plus a real mode.
    blocks = []
    for k in range(n // 2):
        w = 2.0 + 2.0 * k
        s = -0.05 * w
        blocks.append(np.array([[s, w], [-w, s]]))
    A = np.zeros((n, n))
    for k, b in enumerate(blocks):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = b
    T = rng.normal(size=(n, n)) + 3 * np.eye(n)
    A = T @ A @ np.linalg.inv(T)
    B = rng.normal(size=(n, n_u))
    C = rng.normal(size=(n_y + n_r, n))
    return control.ss(
        A,
        B,
        C,
        np.zeros((n_y + n_r, n_u)),
        inputs=[f"vref_G{i + 1}" for i in range(n_u)],
        outputs=[f"P_{i + 1}_{i + 2}" for i in range(n_y)]
        + [f"dw_coi_1_{i + 2}" for i in range(n_r)],
    )


def _fr(sys, s):
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.shape[0] == 0:
        return D.astype(complex)
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


W1 = Weight(2.0, None, 3.0, "W1")
W2 = Weight(0.5, name="W2")
W3 = Weight(0.2, 1.0, 8.0, "W3")


@pytest.mark.parametrize("dist", [("input",), ("output",), ("input", "output")])
def test_channels_are_weight_times_plant(dist):
    G = _design_model()
    n_y = 2
    gp = generalized_plant(G, n_y, W1, W2, W3, disturbance=dist)
    n_u, n_r = 2, 2
    assert (gp.n_zinf, gp.n_z2, gp.n_y, gp.n_u) == (n_u, n_r + n_u, n_y, n_u)
    assert gp.n_w == ("input" in dist) * n_u + ("output" in dist) * n_y
    Gy, Gr = G[:n_y, :], G[n_y:, :]
    for w in (0.1, 1.0, 4.0, 30.0):
        s = 1j * w
        P = _fr(gp.sys, s)
        nw = gp.n_w
        Pu = P[:, nw:]
        # z_inf <- u : W3 I ; z_2 <- u : [W1 Gr ; W2 I] ; y <- u : Gy
        np.testing.assert_allclose(Pu[:n_u], W3.tf(s) * np.eye(n_u), atol=1e-12)
        np.testing.assert_allclose(Pu[n_u : n_u + n_r], W1.tf(s) * _fr(Gr, s), rtol=1e-9)
        np.testing.assert_allclose(Pu[n_u + n_r : 2 * n_u + n_r], W2.tf(s) * np.eye(n_u))
        np.testing.assert_allclose(Pu[2 * n_u + n_r :], _fr(Gy, s), rtol=1e-9)
        Pw = P[:, :nw]
        col = 0
        if "input" in dist:
            # input disturbance acts like u on the plant, not on the weights of u
            blk = Pw[:, col : col + n_u]
            np.testing.assert_allclose(blk[:n_u], 0, atol=1e-12)
            np.testing.assert_allclose(blk[n_u : n_u + n_r], W1.tf(s) * _fr(Gr, s), rtol=1e-9)
            np.testing.assert_allclose(blk[n_u + n_r : 2 * n_u + n_r], 0, atol=1e-12)
            np.testing.assert_allclose(blk[2 * n_u + n_r :], _fr(Gy, s), rtol=1e-9)
            col += n_u
        if "output" in dist:
            blk = Pw[:, col : col + n_y]
            np.testing.assert_allclose(blk[: 2 * n_u + n_r], 0, atol=1e-12)
            np.testing.assert_allclose(blk[2 * n_u + n_r :], np.eye(n_y), atol=1e-12)
    # hinfmix's requirements: D_yu = 0, D_2w = 0
    D = np.asarray(gp.sys.D)
    assert np.all(D[2 * n_u + n_r :, gp.n_w :] == 0)
    assert np.all(D[n_u : 2 * n_u + n_r, : gp.n_w] == 0)


def test_weights():
    assert W1.hf_gain == 0.0 and abs(W1.tf(0) - 2.0) < 1e-12
    assert abs(W3.tf(0) - 0.2) < 1e-12 and abs(W3.hf_gain - 1.6) < 1e-12
    # high-pass: gain rises with frequency
    assert abs(W3.tf(100j)) > abs(W3.tf(0.01j))
    w = weight_from_dict({"gain": 1.0, "pole_hz": 1.0}, "W")
    assert abs(w.pole - 2 * np.pi) < 1e-12
    assert weight_from_dict(0.3, "W2").order == 0
    for bad in ({"gain": 1.0, "zero": 1.0}, {"gain": -1.0}, {"gain": 1.0, "pole": -2.0}, {"x": 1}):
        with pytest.raises(DesignPlantError):
            weight_from_dict(bad, "W")


def test_weight_pole_outside_region_is_rejected():
    G = _design_model()
    regions = [cone(0.15), half_plane(0.05), left_bound(5.0)]
    with pytest.raises(DesignPlantError, match="W3"):
        generalized_plant(G, 2, W1, W2, W3, regions=regions)  # W3 pole at -8 < -5
    gp = generalized_plant(G, 2, W1, W2, Weight(0.2, 1.0, 4.0, "W3"), regions=regions)
    assert np.all(gp.weight_poles.real > -5.0)


def test_bad_plants():
    G = _design_model()
    with pytest.raises(DesignPlantError, match="regulated"):
        generalized_plant(G, 4, W1, W2, W3)
    Gu = control.ss(np.asarray(G.A) + 2 * np.eye(8), G.B, G.C, G.D)
    with pytest.raises(DesignPlantError, match="not stable"):
        generalized_plant(Gu, 2, W1, W2, W3)
    with pytest.raises(DesignPlantError, match="disturbance"):
        generalized_plant(G, 2, W1, W2, W3, disturbance=("state",))


def test_remove_marginal_mode():
    G = _design_model()
    n = 8
    # add an integrator (angle reference) invisible at the outputs
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = G.A
    A[n, :n] = 0.3  # the integrator is driven by the states but does not feed back
    B = np.vstack([G.B, np.ones((1, 2))])
    C = np.hstack([G.C, np.zeros((4, 1))])
    Gm = control.ss(A, B, C, G.D, inputs=list(G.input_labels), outputs=list(G.output_labels))
    Gs, lam = remove_marginal_modes(Gm)
    assert Gs.nstates == n and np.allclose(lam, 0, atol=1e-9)
    for w in (0.3, 3.0):
        np.testing.assert_allclose(_fr(Gs, 1j * w), _fr(Gm, 1j * w), rtol=1e-8)
    C2 = C.copy()
    C2[0, n] = 1.0  # now an output sees it
    with pytest.raises(DesignPlantError, match="seen"):
        remove_marginal_modes(control.ss(A, B, C2, G.D))


def test_reduction_keeps_modes_and_respects_bound():
    G = _design_model(n=12)
    lam = np.linalg.eigvals(np.asarray(G.A))
    keep = [lam[np.argmin(np.abs(lam - (-0.1 + 2j)))]]
    rd = reduce_design_model(G, 6, keep=keep)
    ev = np.linalg.eigvals(np.asarray(rd.sys.A))
    assert np.min(np.abs(ev - keep[0])) < 1e-8
    assert rd.error <= rd.error_bound * (1 + 1e-6) + 1e-12
    assert list(rd.sys.output_labels) == list(G.output_labels)
