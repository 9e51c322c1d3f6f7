"""Tests for wadc.design._norms: H-inf and H2 norms, stability, damping table."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import simpson

from wadc.design._norms import (
    UnstableSystemError,
    damping_table,
    h2_norm,
    hinf_norm,
    is_stable,
)


def _random_stable(rng: np.random.Generator, n: int, m: int, p: int, feedthrough: bool):
    """Random stable system with some lightly damped modes (random real block form)."""
    A = rng.standard_normal((n, n))
    lam = np.linalg.eigvals(A)
    A = A - (lam.real.max() + rng.uniform(0.01, 0.5)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = 0.3 * rng.standard_normal((p, m)) if feedthrough else np.zeros((p, m))
    return control.ss(A, B, C, D)


def _sigma(sys, w: float) -> float:
    return float(np.linalg.norm(np.atleast_2d(sys(1j * w)), 2))


CASES = [
    (seed, n, m, p, seed % 2 == 0)
    for seed, (n, m, p) in enumerate(
        [(1, 1, 1), (2, 1, 1), (3, 2, 1), (4, 1, 3), (5, 2, 2), (6, 3, 2), (6, 1, 1), (7, 2, 3)]
    )
]


@pytest.mark.parametrize("seed,n,m,p,feedthrough", CASES)
def test_hinf_matches_sweep_and_python_control(seed, n, m, p, feedthrough):
    sys = _random_stable(np.random.default_rng(seed), n, m, p, feedthrough)
    gain, w_peak = hinf_norm(sys)
    # The returned frequency attains the returned gain.
    if np.isfinite(w_peak):
        assert _sigma(sys, w_peak) == pytest.approx(gain, rel=1e-9)
    else:
        assert np.linalg.norm(sys.D, 2) == pytest.approx(gain, rel=1e-12)
    # No frequency of a dense sweep (plus the pole frequencies) exceeds it.
    ws = np.concatenate([[0.0], np.logspace(-3, 3, 3000), np.abs(np.linalg.eigvals(sys.A).imag)])
    sweep = max(_sigma(sys, w) for w in ws)
    assert sweep <= gain * (1 + 1e-9)
    assert gain <= sweep * (1 + 2e-2)  # the sweep is dense enough to come within 2 %
    assert gain == pytest.approx(control.norm(sys, "inf"), rel=1e-6)


def test_hinf_lightly_damped_resonance():
    # 1/(s^2 + 2 zeta wn s + wn^2): peak 1/(2 zeta sqrt(1 - zeta^2) wn^2) at wn sqrt(1 - 2 zeta^2)
    zeta, wn = 1e-4, 3.0
    sys = control.ss(control.tf([1.0], [1.0, 2 * zeta * wn, wn**2]))
    gain, w = hinf_norm(sys)
    assert gain == pytest.approx(1 / (2 * zeta * math.sqrt(1 - zeta**2) * wn**2), rel=1e-8)
    assert w == pytest.approx(wn * math.sqrt(1 - 2 * zeta**2), rel=1e-8)


def test_hinf_peak_at_infinity_and_zero_system():
    gain, w = hinf_norm(control.ss(control.tf([10.0, 1.0], [1.0, 1.0])))
    assert gain == pytest.approx(10.0, rel=1e-12) and math.isinf(w)
    assert hinf_norm(control.ss(-np.eye(2), np.zeros((2, 1)), np.ones((1, 2)), 0.0))[0] == 0.0


def test_unstable_raises_where_python_control_does_not():
    unstable = control.ss(control.tf([1.0], [1.0, -1.0]))
    assert control.norm(unstable, "inf") == pytest.approx(1.0)  # python-control ignores it
    assert not is_stable(unstable)
    with pytest.raises(UnstableSystemError):
        hinf_norm(unstable)
    with pytest.raises(UnstableSystemError):
        h2_norm(unstable)
    integrator = control.ss(control.tf([1.0], [1.0, 0.0]))
    assert not is_stable(integrator)
    with pytest.raises(UnstableSystemError):
        hinf_norm(integrator)


@pytest.mark.parametrize("seed", range(4))
def test_h2_matches_impulse_energy(seed):
    sys = _random_stable(np.random.default_rng(100 + seed), 4, 2, 2, feedthrough=False)
    A, B, C = sys.A, sys.B, sys.C
    # ||G||_2^2 = int_0^inf ||C exp(At) B||_F^2 dt, Simpson on a fine grid
    decay = -np.linalg.eigvals(A).real.max()
    T = 40.0 / decay
    t = np.linspace(0.0, T, 8001)
    step = sla.expm(A * (t[1] - t[0]))
    E, vals = B.copy(), []
    for _ in t:
        vals.append(np.sum((C @ E) ** 2))
        E = step @ E
    energy = simpson(np.array(vals), x=t)
    assert h2_norm(sys) == pytest.approx(math.sqrt(energy), rel=1e-6)
    assert h2_norm(sys) == pytest.approx(control.norm(sys, 2), rel=1e-9)


def test_h2_feedthrough_is_inf():
    sys = control.ss(-1.0, 1.0, 1.0, 0.5)
    assert h2_norm(sys) == math.inf


def test_discrete_time():
    sysc = _random_stable(np.random.default_rng(7), 4, 2, 2, feedthrough=True)
    sysd = control.c2d(sysc, 0.1)
    gain, w = hinf_norm(sysd)
    assert gain == pytest.approx(control.norm(sysd, "inf"), rel=1e-6)
    assert 0.0 <= w <= math.pi / 0.1 + 1e-12
    z = np.exp(1j * w * 0.1)
    assert float(np.linalg.norm(sysd(z), 2)) == pytest.approx(gain, rel=1e-8)
    assert h2_norm(sysd) == pytest.approx(control.norm(sysd, 2), rel=1e-8)
    assert not is_stable(control.ss(1.01, 1.0, 1.0, 0.0, 0.1))


def test_damping_table():
    # modes -0.1 +/- 2j (0.318 Hz, 5 %) and -3
    sys = control.ss(control.tf([1.0], np.polymul([1.0, 0.2, 4.01], [1.0, 3.0])))
    tab = damping_table(sys)
    assert len(tab) == 2  # one of the conjugate pair + the real mode
    assert tab.eigenvalues[0] == pytest.approx(-0.1 + 2.0j)
    assert tab.freq_hz[0] == pytest.approx(2.0 / (2 * math.pi))
    assert tab.damping[0] == pytest.approx(0.1 / abs(-0.1 + 2.0j))
    assert tab.damping[1] == pytest.approx(1.0)
    assert "freq (Hz)" in str(tab)
    full = damping_table(sys, positive_imag_only=False, sort="freq")
    assert len(full) == 3
