"""Damping estimation from time responses against synthetic signals and the linear model."""

from __future__ import annotations

import numpy as np
import pytest

from wadc.grid import (
    BusFault,
    dominant_mode,
    matrix_pencil,
    modal_analysis,
    settling_time,
    simulate,
)


def _ringdown(t, modes, offset=0.0):
    y = np.full_like(t, offset)
    for f, zeta, amp, phi in modes:
        wn = 2 * np.pi * f / np.sqrt(1 - zeta**2)
        y += amp * np.exp(-zeta * wn * t) * np.cos(2 * np.pi * f * t + phi)
    return y


def test_single_mode_exact():
    t = np.arange(0, 10, 1 / 30)
    y = _ringdown(t, [(0.62, 0.05, 1.3, 0.4)])
    m = dominant_mode(t, y, detrend=False)
    assert m.freq_hz == pytest.approx(0.62, rel=1e-6)
    assert m.damping == pytest.approx(0.05, rel=1e-5)
    assert m.amplitude == pytest.approx(1.3, rel=1e-5)


def test_two_modes_with_noise_and_offset():
    rng = np.random.default_rng(1)
    t = np.arange(0, 15, 1 / 60)
    y = _ringdown(t, [(0.65, 0.06, 1.0, 0.0), (1.02, 0.035, 0.5, 1.0)], offset=2.0)
    y += 0.01 * rng.standard_normal(len(t))
    modes = matrix_pencil(t, y, order=6)
    by_f = sorted(modes[:2], key=lambda m: m.freq_hz)
    assert by_f[0].freq_hz == pytest.approx(0.65, abs=0.005)
    assert by_f[0].damping == pytest.approx(0.06, abs=0.005)
    assert by_f[1].freq_hz == pytest.approx(1.02, abs=0.01)
    assert by_f[1].damping == pytest.approx(0.035, abs=0.008)


def test_fit_error_measures_what_the_fit_leaves_out():
    t = np.arange(0, 15, 1 / 30)
    two = _ringdown(t, [(0.65, 0.06, 1.0, 0.0), (1.02, 0.035, 1.0, 1.0)])
    full = matrix_pencil(t, two, detrend=False)
    assert full[0].fit_error < 1e-6 and full[0].reliable
    assert {m.fit_error for m in full} == {full[0].fit_error}  # one figure per fit
    # one real sinusoid (order 2) for a signal made of two equal ones: at least half is left
    one = matrix_pencil(t, two, order=2, detrend=False)
    assert one[0].fit_error > np.sqrt(0.5) and not one[0].reliable
    # a swing held at a limit (clipped at 30 % of its amplitude) is not a sum of damped modes
    clipped = np.clip(_ringdown(t, [(0.65, 0.02, 1.0, 0.0)]), -0.3, 0.3)
    assert matrix_pencil(t, clipped, order=2, detrend=False)[0].fit_error > 0.1


def test_estimate_matches_linear_model_on_nonlinear_ringdown(model39, lin39):
    """A small torque pulse at G1 rings the G1-vs-rest mode; its damping from the nonlinear
    response agrees with the eigenvalue."""
    from wadc.grid import TorquePulse

    res = simulate(model39, 15.0, [TorquePulse("G1", 0.0, 0.1, 2.0)])
    keep = res.t >= 0.5
    ma = modal_analysis(lin39.A, model39)
    target = ma.interarea()[0]
    est = dominant_mode(res.t[keep][::4], res["P_1_39"][keep][::4], band_hz=(0.5, 0.8), order=30)
    assert est.freq_hz == pytest.approx(target.freq_hz, abs=0.01)
    assert est.damping == pytest.approx(target.damping, abs=0.01)


def test_settling_time():
    t = np.arange(0, 30, 0.01)
    y = np.exp(-0.5 * t) * np.cos(2 * np.pi * t)
    ts = settling_time(t, y, band=0.05)
    assert ts == pytest.approx(np.log(20) / 0.5, abs=0.6)
    assert settling_time(t, np.cos(t)) == float("inf")


def test_fault_response_has_an_interarea_mode(model39):
    res = simulate(model39, 10.0, [BusFault(16, 1.0, 1.0 + 4 / 60)])
    keep = res.t >= 1.2
    m = dominant_mode(res.t[keep][::2], res["P_16_17"][keep][::2], order=20)
    assert m is not None and 0.5 < m.freq_hz < 1.2 and 0 < m.damping < 0.2


def test_bad_input():
    with pytest.raises(ValueError, match="uniformly"):
        matrix_pencil(np.r_[0, 1, 3, 4, 5, 6, 7, 8.0], np.ones(8))
