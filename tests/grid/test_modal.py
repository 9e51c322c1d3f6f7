"""Modal analysis of the 39-bus system: groups, interarea modes, eigenvector algebra."""

from __future__ import annotations

import numpy as np

from wadc.grid import coherent_groups, eig, modal_analysis


def test_coherent_groups_are_the_papers(model39, lin39):
    groups = coherent_groups(lin39.A, model39)
    assert sorted(map(sorted, groups)) == sorted(
        map(sorted, [["G1"], ["G2", "G3"], ["G4", "G5", "G6", "G7"], ["G8", "G9", "G10"]])
    )


def test_interarea_modes(model39, lin39):
    ma = modal_analysis(lin39.A, model39)
    inter = ma.interarea()
    assert len(inter) >= 2
    slowest = inter[0]
    assert 0.5 < slowest.freq_hz < 0.8  # G1 against the rest (about 0.6 Hz)
    assert max(slowest.participation, key=slowest.participation.get) == "G1"
    others = [g for g, s in slowest.shape.items() if g != "G1" and abs(s) > 0.3]
    g1 = slowest.shape["G1"]
    for g in others:  # every other machine swings against G1
        assert np.cos(np.angle(slowest.shape[g]) - np.angle(g1)) < 0
    assert all(m.damping > 0 for m in ma.modes)
    local = [m for m in ma.modes if m.kind == "local"]
    assert local and all(m.inter_group_share < 0.5 for m in local)


def test_eigenvectors_and_participation(lin39):
    w, right, left = eig(lin39.A)
    assert np.allclose(left @ right, np.eye(len(w)), atol=1e-8)
    assert np.allclose(lin39.A @ right, right * w, atol=1e-8)
    ma_part = np.abs(right * left.T)
    ma_part /= ma_part.sum(axis=0)
    assert np.allclose(ma_part.sum(axis=0), 1.0)


def test_json_document_shape(model39, lin39):
    doc = modal_analysis(lin39.A, model39).to_dict()
    assert set(doc) == {"modes", "groups"}
    mode = doc["modes"][0]
    assert {"real", "imag", "freq_hz", "damping", "kind", "participation"} <= set(mode)
    assert set(mode["participation"]) == {f"G{k}" for k in range(1, 11)}
