"""Tests of wadc.design._measures (geometric measures of modal controllability/observability)."""

import json

import control as ct
import numpy as np
import pytest

from wadc.design._measures import (
    MeasureTable,
    format_ranking,
    geometric_measures,
    rank_signals,
    signal_kind,
)


def _hand_system():
    # A = [[-1, 1], [0, -2]]: lambda = -1, phi = (1, 0), psi = (1, 1);
    #                         lambda = -2, phi = (1, -1), psi = (0, -1)   (psi phi = 1)
    A = [[-1.0, 1.0], [0.0, -2.0]]
    B = np.eye(2)
    C = np.eye(2)
    return ct.ss(A, B, C, 0, inputs=["u1", "u2"], outputs=["y1", "y2"])


def test_hand_computed_two_state():
    t = geometric_measures(_hand_system(), [-1.0, -2.0])
    assert isinstance(t, MeasureTable)
    np.testing.assert_allclose(t.eigenvalues, [-1.0, -2.0])
    r2 = 1 / np.sqrt(2)
    # gci = |psi b| / (|psi| |b|)
    np.testing.assert_allclose(t.gci, [[r2, r2], [0.0, 1.0]], atol=1e-12)
    # goi = |c phi| / (|c| |phi|)
    np.testing.assert_allclose(t.goi, [[1.0, 0.0], [r2, r2]], atol=1e-12)
    np.testing.assert_allclose(t.joint("u2", "y1"), [r2, r2], atol=1e-12)
    assert t.pairs == (("u1", "y1"), ("u1", "y2"), ("u2", "y1"), ("u2", "y2"))
    np.testing.assert_allclose(t.gcoi[:, 2], t.joint("u2", "y1"))
    # residues = partial fractions of G = C (sI - A)^-1 B:
    # G11 = 1/(s+1), G12 = 1/((s+1)(s+2)) = 1/(s+1) - 1/(s+2), G22 = 1/(s+2), G21 = 0
    np.testing.assert_allclose(t.residue("u1", "y1"), [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(t.residue("u2", "y1"), [1.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(t.residue("u2", "y2"), [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(t.residue("u1", "y2"), [0.0, 0.0], atol=1e-12)


def test_pairs_and_subsets():
    t = geometric_measures(
        _hand_system(), [-2.0], inputs=["u2"], outputs=["y2", "y1"], pairs=[("u2", "y1")]
    )
    assert t.inputs == ("u2",) and t.outputs == ("y2", "y1")
    np.testing.assert_allclose(t.gcoi, [[1 / np.sqrt(2)]])
    with pytest.raises(KeyError):
        geometric_measures(_hand_system(), inputs=["nope"])
    with pytest.raises(ValueError, match="no eigenvalue near"):
        geometric_measures(_hand_system(), [-3.0])


def _random_oscillatory(rng, n=8, m=3, p=4):
    A = rng.standard_normal((n, n))
    A -= (np.linalg.eigvals(A).real.max() + 0.3) * np.eye(n)
    return ct.ss(
        A,
        rng.standard_normal((n, m)),
        rng.standard_normal((p, n)),
        0,
        inputs=[f"u{i}" for i in range(m)],
        outputs=[f"y{i}" for i in range(p)],
    )


def test_scale_invariance_measures_not_residues():
    rng = np.random.default_rng(1)
    sys = _random_oscillatory(rng)
    Tin = np.diag([1e3, 1.0, 0.01])  # rescale inputs (e.g. pu -> MW, rad -> deg)
    Tout = np.diag([1.0, 1e-3, 57.3, 1.0])
    scaled = ct.ss(
        sys.A, sys.B @ Tin, Tout @ sys.C, 0, inputs=sys.input_labels, outputs=sys.output_labels
    )
    t0 = geometric_measures(sys)
    t1 = geometric_measures(scaled)
    np.testing.assert_allclose(t0.eigenvalues, t1.eigenvalues, rtol=1e-12)
    np.testing.assert_allclose(t1.gci, t0.gci, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(t1.goi, t0.goi, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(t1.gcoi, t0.gcoi, rtol=1e-9, atol=1e-12)
    # residues scale with the signals
    expected = t0.residues * np.diag(Tout)[None, :, None] * np.diag(Tin)[None, None, :]
    np.testing.assert_allclose(t1.residues, expected, rtol=1e-8, atol=1e-12)
    assert not np.allclose(np.abs(t1.residues), np.abs(t0.residues))
    assert np.all((t0.gci >= 0) & (t0.gci <= 1)) and np.all((t0.goi >= 0) & (t0.goi <= 1))


def test_scale_invariance_state_scaling_changes_nothing_for_residues():
    # residues are invariant to a state transformation (they are transfer-function data)
    rng = np.random.default_rng(2)
    sys = _random_oscillatory(rng, n=6, m=2, p=2)
    T = rng.standard_normal((6, 6)) + 3 * np.eye(6)
    Ti = np.linalg.inv(T)
    sys2 = ct.ss(
        Ti @ sys.A @ T, Ti @ sys.B, sys.C @ T, 0, inputs=sys.input_labels, outputs=sys.output_labels
    )
    t0, t1 = geometric_measures(sys), geometric_measures(sys2)
    np.testing.assert_allclose(t1.residues, t0.residues, rtol=1e-7, atol=1e-10)


def _modal_system():
    # two oscillatory modes in real modal form + an angle-reference integrator (zero mode)
    def blk(s, w):
        return np.array([[s, w], [-w, s]])

    A = np.zeros((5, 5))
    A[:2, :2] = blk(-0.1, 2 * np.pi * 0.5)  # mode 1: 0.5 Hz
    A[2:4, 2:4] = blk(-0.3, 2 * np.pi * 1.2)  # mode 2: 1.2 Hz
    B = np.zeros((5, 2))
    B[0, 0] = 1.0  # vref_G3 drives mode 1 only
    B[2, 1] = 1.0  # vref_G7 drives mode 2 only
    B[4, :] = 1.0  # and both drive the zero mode
    C = np.zeros((5, 5))
    C[0, 0] = 2.0  # P_16_17 sees mode 1 only
    C[1, 2] = 1.0  # P_1_2 sees mode 2 only
    C[2, [0, 2]] = [1.0, 1.0]  # w_G5 sees both, equally
    C[3, [1, 2]] = [0.1, 1.0]  # dVa_3_4 sees mode 1 weakly
    C[4, 4] = 1.0  # Va_30 sees the zero mode only
    return ct.ss(
        A,
        B,
        C,
        0,
        inputs=["vref_G3", "vref_G7"],
        outputs=["P_16_17", "P_1_2", "w_G5", "dVa_3_4", "Va_30"],
    )


def test_modal_form_obvious_answer():
    sys = _modal_system()
    t = geometric_measures(sys, exclude=[0.0])
    # default order: increasing damping -> mode 1 first; one of each pair; zero mode excluded
    assert t.nmodes == 2
    np.testing.assert_allclose(t.frequency_hz, [0.5, 1.2])
    assert np.all(t.eigenvalues.imag > 0)
    r2 = 1 / np.sqrt(2)
    # b = e_mode + e_zero: |psi b| = 1/sqrt(2), |b| = sqrt(2)
    np.testing.assert_allclose(t.gci, [[0.5, 0.0], [0.0, 0.5]], atol=1e-12)
    np.testing.assert_allclose(t.goi[:, t.outputs.index("P_16_17")], [r2, 0.0], atol=1e-12)
    np.testing.assert_allclose(t.goi[:, t.outputs.index("Va_30")], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(t.goi[:, t.outputs.index("w_G5")], [0.5, 0.5], atol=1e-12)

    r1 = rank_signals(t, 0)
    assert r1.inputs[0][0] == "vref_G3"
    assert r1.best_output("P_")[0] == "P_16_17"
    assert set(r1.outputs) == {"P_", "w_", "dVa_", "Va_"}
    r2_ = rank_signals(t, complex(-0.3, -2 * np.pi * 1.2))  # conjugate eigenvalue accepted
    assert r2_.inputs[0][0] == "vref_G7"
    assert r2_.best_output("P_")[0] == "P_1_2"
    assert [n for n, _ in r2_.outputs["P_"]] == ["P_1_2", "P_16_17"]

    text = format_ranking([r1, r2_], top=2, kinds=["P_", "w_", "dVa_"], labels=["1", "2"])
    lines = text.splitlines()
    assert lines[0].split()[:3] == ["mode", "f", "(Hz)"]
    assert "P_16_17 0.707" in lines[2] and "vref_G3 0.500" in lines[2]
    assert lines[2].split()[:3] == ["1", "0.500", "3.18"]
    assert len(lines) == 2 + 4
    json.dumps(t.to_dict())
    json.dumps(r1.to_dict())


def test_zero_mode_and_conjugates():
    sys = _modal_system()
    t_all = geometric_measures(sys)
    assert t_all.nmodes == 3  # two pairs -> 2 modes, plus the zero mode
    z = t_all.mode_row(0.0)
    assert abs(t_all.eigenvalues[z]) < 1e-12 and t_all.damping_ratio[z] == 1.0
    assert t_all.goi[z, t_all.outputs.index("Va_30")] == pytest.approx(1.0)
    # both members of a pair, given as eigenvalues or indices, give one row
    ev = np.linalg.eigvals(sys.A)
    k = int(np.argmin(np.abs(ev - complex(-0.1, -np.pi))))
    t = geometric_measures(sys, [complex(-0.1, np.pi), k, complex(-0.1, -np.pi)])
    assert t.nmodes == 1 and t.eigenvalues[0].imag > 0
    t = geometric_measures(sys, exclude=[complex(-0.1, -np.pi), 0.0])
    np.testing.assert_allclose(t.frequency_hz, [1.2])
    with pytest.raises(ValueError, match="no modes left"):
        geometric_measures(sys, [0.0], exclude=[0.0])


def test_kind_of_mapping_and_callable():
    sys = _modal_system()
    t = geometric_measures(sys, exclude=[0.0])
    r = rank_signals(t, 0, {"w_G5": "speed"}, top=1)
    assert "speed" in r.outputs and "w_" not in r.outputs and "P_" in r.outputs
    assert all(len(v) == 1 for v in r.outputs.values()) and len(r.inputs) == 1
    r = rank_signals(t, 0, lambda name: "all")
    assert list(r.outputs) == ["all"] and r.outputs["all"][0][0] == "P_16_17"
    assert signal_kind("dVa_1_2") == "dVa_" and signal_kind("Va_1") == "Va_"
    assert signal_kind("dw_coi_1_2") == "dw_coi_" and signal_kind("w_G1") == "w_"
    assert signal_kind("I_16_17_2") == "I_" and signal_kind("x") == "other"


def test_repeated_eigenvalue_warns():
    A = np.array([[-1.0, 1.0], [0.0, -1.0]])  # defective
    sys = ct.ss(A, np.eye(2), np.eye(2), 0)
    with pytest.warns(UserWarning, match="condition"):
        geometric_measures(sys)
