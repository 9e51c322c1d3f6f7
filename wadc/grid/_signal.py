"""Modal estimation from time responses: the matrix pencil method, and settling time.

References
----------
Y. Hua and T. K. Sarkar, "Matrix pencil method for estimating parameters of exponentially
damped/undamped sinusoids in noise," IEEE Trans. ASSP 38(5), 1990.
IEEE PES TR-15, "Identification of Electromechanical Modes in Power Systems," 2012 (ringdown
analysis of interarea oscillations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FIT_ERROR_LIMIT = 0.25
"""Largest :attr:`RingdownMode.fit_error` (-) of a fit whose damping is taken at face value."""


@dataclass(frozen=True)
class RingdownMode:
    """One damped sinusoid ``A exp(sigma t) cos(omega t + phi)`` fitted to a response.

    Attributes
    ----------
    freq_hz : float
        Damped frequency (Hz).
    damping : float
        Damping ratio ``-sigma / |s|`` (-).
    sigma : float
        Real part of the pole (1/s).
    amplitude : float
        Initial amplitude, in the unit of the signal.
    phase_rad : float
        Initial phase (rad).
    fit_error : float
        Relative RMS error (-) of the whole fit (every exponential found, this mode among
        them) against the detrended signal: ``||y - y_fit|| / ||y||``. The same for all the
        modes of one fit. Under 1 % for a clean ringdown and 0.5-7 % for the 39-bus fault
        responses of the scenario library; above :data:`FIT_ERROR_LIMIT` the fitted modes do
        not describe the response (for example a swing held at a limit, or too few modes asked
        for) and their damping should not be trusted. A small error does not make the choice
        of the dominant mode unambiguous when two modes of similar size share the band.
    """

    freq_hz: float
    damping: float
    sigma: float
    amplitude: float
    phase_rad: float
    fit_error: float = float("nan")

    @property
    def reliable(self) -> bool:
        """True if :attr:`fit_error` is at most :data:`FIT_ERROR_LIMIT`."""
        return bool(self.fit_error <= FIT_ERROR_LIMIT)

    def to_dict(self) -> dict[str, float]:
        """The attributes as a dictionary (JSON-ready)."""
        return {
            "freq_hz": self.freq_hz,
            "damping": self.damping,
            "sigma": self.sigma,
            "amplitude": self.amplitude,
            "phase_rad": self.phase_rad,
            "fit_error": self.fit_error,
        }


def matrix_pencil(
    t: np.ndarray,
    y: np.ndarray,
    order: int | None = None,
    pencil: float = 1 / 3,
    rel_sv_tol: float = 1e-3,
    detrend: bool = True,
) -> list[RingdownMode]:
    """Fit damped sinusoids to a uniformly sampled ringdown by the matrix pencil method.

    Parameters
    ----------
    t, y : ndarray
        Uniformly spaced sample times (s) and the signal.
    order : int, optional
        Number of complex exponentials (a real sinusoid counts two). By default from the singular
        values of the Hankel matrix: those above ``rel_sv_tol`` times the largest.
    pencil : float
        Pencil parameter as a fraction of the number of samples (Hua & Sarkar recommend N/3 to
        N/2).
    detrend : bool
        Remove the final value (mean of the last tenth) first, so that a new steady state does
        not appear as a slow mode.

    Returns
    -------
    list of RingdownMode
        Oscillatory modes (positive frequency), largest amplitude first, each with the fit's
        :attr:`~RingdownMode.fit_error`.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or len(t) < 8:
        raise ValueError("matrix_pencil: t and y must be 1-D of equal length >= 8")
    dt = float(np.mean(np.diff(t)))
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-12):
        raise ValueError("matrix_pencil: samples must be uniformly spaced")
    if detrend:
        y = y - np.mean(y[-max(1, len(y) // 10) :])
    n = len(y)
    lp = max(2, int(pencil * n))
    hankel = np.lib.stride_tricks.sliding_window_view(y, lp + 1)  # (n - lp) x (lp + 1)
    _, s, vh = np.linalg.svd(hankel, full_matrices=False)
    if order is None:
        order = int(np.sum(s > rel_sv_tol * s[0]))
    order = max(1, min(order, lp))
    v = vh[:order].conj().T  # (lp + 1) x order
    v1, v2 = v[:-1], v[1:]
    z = np.linalg.eigvals(np.linalg.pinv(v1) @ v2)
    z = z[np.abs(z) > 1e-12]
    s_poles = np.log(z) / dt
    # Amplitudes by least squares on the Vandermonde matrix.
    k = np.arange(n)[:, None]
    vander = z[None, :] ** k
    res = np.linalg.lstsq(vander, y.astype(complex), rcond=None)[0]
    norm = float(np.linalg.norm(y))
    resid = float(np.linalg.norm(y - (vander @ res).real))
    fit_error = resid / norm if norm > 0 else 0.0
    modes = []
    for sp, r in zip(s_poles, res, strict=True):
        if sp.imag <= 1e-9:
            continue
        amp = 2 * abs(r)
        modes.append(
            RingdownMode(
                freq_hz=float(sp.imag / (2 * np.pi)),
                damping=float(-sp.real / abs(sp)),
                sigma=float(sp.real),
                amplitude=float(amp),
                phase_rad=float(np.angle(r)),
                fit_error=fit_error,
            )
        )
    return sorted(modes, key=lambda m: -m.amplitude)


def dominant_mode(
    t: np.ndarray,
    y: np.ndarray,
    band_hz: tuple[float, float] = (0.1, 2.5),
    **kwargs,
) -> RingdownMode | None:
    """The largest-amplitude mode in a frequency band (the interarea band by default)."""
    for m in matrix_pencil(t, y, **kwargs):
        if band_hz[0] <= m.freq_hz <= band_hz[1]:
            return m
    return None


def settling_time(t: np.ndarray, y: np.ndarray, band: float = 0.05, t0: float = 0.0) -> float:
    """Time after ``t0`` (s) after which ``y`` stays within ``band`` of its peak deviation.

    The deviation is taken from the final value (mean of the last tenth). Returns ``inf`` when
    the response has not settled by the end of the record.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    keep = t >= t0
    t, y = t[keep], y[keep]
    dev = np.abs(y - np.mean(y[-max(1, len(y) // 10) :]))
    peak = dev.max(initial=0.0)
    if peak == 0:
        return 0.0
    outside = np.flatnonzero(dev > band * peak)
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    if last >= len(t) - max(1, len(t) // 10):
        return float("inf")
    return float(t[last + 1] - t0)
