"""System norms, stability and modal damping for python-control state-space models.

The H-infinity norm is computed by the Hamiltonian bisection of Boyd & Balakrishnan with the
quadratically convergent level-set iteration of Bruinsma & Steinbuch; the H2 norm from a
Gramian. Unlike :func:`control.norm`, every function here checks stability first and raises
:class:`UnstableSystemError` on an unstable system (``control.norm(1/(s-1), 'inf')`` returns 1).

References
----------
.. [1] S. Boyd, V. Balakrishnan and P. Kabamba, "A bisection method for computing the
   H-infinity norm of a transfer matrix and related problems", Math. Control Signals Systems,
   2:207-219, 1989.
.. [2] S. Boyd and V. Balakrishnan, "A regularity result for the singular values of a transfer
   matrix and a quadratically convergent algorithm for computing its L-infinity norm",
   Systems & Control Letters, 15:1-7, 1990.
.. [3] N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the H-infinity norm of a
   transfer function matrix", Systems & Control Letters, 14:287-293, 1990.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

__all__ = [
    "UnstableSystemError",
    "DampingTable",
    "is_stable",
    "hinf_norm",
    "h2_norm",
    "damping_table",
]


class UnstableSystemError(ValueError):
    """Raised when a norm is requested for a system that is not asymptotically stable."""


def _ss_data(sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(sys, control.StateSpace):
        sys = control.ss(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    return A.reshape(n, n), B.reshape(n, -1), C.reshape(-1, n), D.reshape(C.shape[0], B.shape[1])


def _is_discrete(sys: control.StateSpace) -> bool:
    return bool(control.isdtime(sys, strict=True))


def is_stable(sys: control.StateSpace, margin: float = 0.0) -> bool:
    """Return True if the system is asymptotically stable.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous- or discrete-time system.
    margin : float, optional
        Required stability margin. Continuous time: every eigenvalue of ``A`` must satisfy
        ``Re(lambda) < -margin`` (rad/s). Discrete time: ``|lambda| < 1 - margin``.
        A small relative tolerance (``1e-12 * max(1, |lambda|)``) is subtracted so that
        eigenvalues numerically on the boundary (integrators, angle-reference modes) count as
        unstable.

    Returns
    -------
    bool
    """
    A = _ss_data(sys)[0]
    if A.shape[0] == 0:
        return True
    lam = np.linalg.eigvals(A)
    tol = 1e-12 * np.maximum(1.0, np.abs(lam))
    if _is_discrete(sys):
        return bool(np.all(np.abs(lam) < 1.0 - margin - tol))
    return bool(np.all(lam.real < -margin - tol))


def _require_stable(sys: control.StateSpace, what: str) -> None:
    if not is_stable(sys):
        lam = np.linalg.eigvals(_ss_data(sys)[0])
        worst = lam[np.argmax(np.abs(lam) if _is_discrete(sys) else lam.real)]
        raise UnstableSystemError(
            f"{what}: the system is not asymptotically stable (worst eigenvalue {worst:.6g}); "
            "the norm is infinite"
        )


def _sigma_max(A, B, C, D, w: float) -> float:
    """Largest singular value of ``C (jw I - A)^-1 B + D``."""
    n = A.shape[0]
    if not np.isfinite(w):
        G = D
    else:
        G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
    return float(np.linalg.norm(G, 2)) if G.size else 0.0


def _hinf_continuous(A, B, C, D, rtol: float, max_iter: int) -> tuple[float, float]:
    n = A.shape[0]
    if B.shape[1] == 0 or C.shape[0] == 0:
        return 0.0, 0.0
    d_norm = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if n == 0:
        return d_norm, math.inf
    lam = np.linalg.eigvals(A)
    # Lower bound: D (w = inf), DC gain and the gain at every pole's natural/damped frequency.
    cand = [0.0] + sorted({abs(float(x.imag)) for x in lam} | {float(abs(x)) for x in lam})
    gam_lb, w_peak = d_norm, math.inf
    for w in cand:
        s = _sigma_max(A, B, C, D, w)
        if s > gam_lb:
            gam_lb, w_peak = s, w
    if gam_lb == 0.0:
        return 0.0, 0.0
    n_u = B.shape[1]
    n_y = C.shape[0]
    for _ in range(max_iter):
        gam = (1.0 + 2.0 * rtol) * gam_lb
        # Hamiltonian of Boyd-Balakrishnan-Kabamba: it has an eigenvalue jw iff gam is a
        # singular value of G(jw).
        R = gam**2 * np.eye(n_u) - D.T @ D
        Ri = np.linalg.inv(R)
        H = np.block(
            [
                [A + B @ Ri @ D.T @ C, B @ Ri @ B.T],
                [-C.T @ (np.eye(n_y) + D @ Ri @ D.T) @ C, -(A + B @ Ri @ D.T @ C).T],
            ]
        )
        ev = np.linalg.eigvals(H)
        scale = max(1.0, float(np.max(np.abs(ev))))
        # Unstructured eig perturbs imaginary eigenvalues off the axis by O(sqrt(eps)) at
        # near-multiple eigenvalues: use a loose test. A spurious candidate only costs one
        # more gain evaluation, since gam_lb is always an evaluated gain.
        imag = ev[(np.abs(ev.real) < 1e-5 * scale) & (ev.imag >= 0.0)]
        if imag.size == 0:
            break
        ws = np.sort(imag.imag)
        if ws.size == 1:
            mids = ws
        else:
            mids = 0.5 * (ws[:-1] + ws[1:])
        improved = False
        for w in mids:
            s = _sigma_max(A, B, C, D, float(w))
            if s > gam_lb:
                gam_lb, w_peak, improved = s, float(w), True
        if not improved:
            # Imaginary eigenvalues at the level (1+2 rtol) gam_lb without a larger singular
            # value between them: the peak is within the tolerance.
            break
    return gam_lb, w_peak


def _bilinear_to_continuous(A, B, C, D):
    """Map a stable discrete system to a continuous one with the same H-inf norm.

    Uses ``s = (z - 1)/(z + 1)`` so that ``z = exp(j theta)`` maps to ``s = j tan(theta/2)``.
    """
    n = A.shape[0]
    F = np.linalg.inv(A + np.eye(n))
    Ac = F @ (A - np.eye(n))
    Bc = math.sqrt(2.0) * F @ B
    Cc = math.sqrt(2.0) * C @ F
    Dc = D - C @ F @ B
    return Ac, Bc, Cc, Dc


def hinf_norm(
    sys: control.StateSpace, *, rtol: float = 1e-10, max_iter: int = 100
) -> tuple[float, float]:
    """H-infinity norm (peak gain) of a stable system and the frequency of the peak.

    Parameters
    ----------
    sys : control.StateSpace
        Asymptotically stable continuous- or discrete-time system.
    rtol : float, optional
        Relative tolerance of the level-set iteration on the peak gain.
    max_iter : int, optional
        Maximum number of Hamiltonian eigenvalue problems.

    Returns
    -------
    gain : float
        ``sup_w sigma_max(G(jw))`` (in the units of output per unit of input).
    freq : float
        Frequency of the peak in rad/s (``inf`` if the peak is the feedthrough ``D``; for a
        discrete system, ``pi/dt`` is the Nyquist frequency). Zero for a zero system.

    Raises
    ------
    UnstableSystemError
        If ``sys`` is not asymptotically stable.

    Notes
    -----
    Level-set iteration of Bruinsma & Steinbuch (1990) on the Hamiltonian of Boyd, Balakrishnan
    & Kabamba (1989); discrete systems go through the bilinear map ``s = (z-1)/(z+1)``, which
    preserves the norm.
    """
    _require_stable(sys, "hinf_norm")
    A, B, C, D = _ss_data(sys)
    if not _is_discrete(sys):
        return _hinf_continuous(A, B, C, D, rtol, max_iter)
    dt = float(sys.dt) if sys.dt not in (None, True) else 1.0
    if A.shape[0] == 0:
        return (float(np.linalg.norm(D, 2)) if D.size else 0.0), 0.0
    gain, wc = _hinf_continuous(*_bilinear_to_continuous(A, B, C, D), rtol, max_iter)
    theta = math.pi if not np.isfinite(wc) else 2.0 * math.atan(wc)
    return gain, theta / dt


def h2_norm(sys: control.StateSpace) -> float:
    """H2 norm of a stable system from its controllability Gramian.

    Parameters
    ----------
    sys : control.StateSpace
        Asymptotically stable continuous- or discrete-time system.

    Returns
    -------
    float
        ``sqrt(trace(C Wc C^T))`` with ``A Wc + Wc A^T + B B^T = 0`` (continuous time) or
        ``sqrt(trace(C Wc C^T + D D^T))`` with ``A Wc A^T - Wc + B B^T = 0`` (discrete time).
        For a continuous-time system with ``D != 0`` the H2 norm is infinite and ``math.inf``
        is returned (no exception).

    Raises
    ------
    UnstableSystemError
        If ``sys`` is not asymptotically stable.
    """
    _require_stable(sys, "h2_norm")
    A, B, C, D = _ss_data(sys)
    discrete = _is_discrete(sys)
    if not discrete and D.size and np.any(D != 0.0):
        return math.inf
    if A.shape[0] == 0:
        return float(np.linalg.norm(D, "fro")) if discrete and D.size else 0.0
    if discrete:
        W = sla.solve_discrete_lyapunov(A, B @ B.T)
        val = np.trace(C @ W @ C.T) + np.trace(D @ D.T)
    else:
        W = sla.solve_continuous_lyapunov(A, -B @ B.T)
        val = np.trace(C @ W @ C.T)
    return float(math.sqrt(max(float(val), 0.0)))


@dataclass(frozen=True)
class DampingTable:
    """Modal table of a state-space model (see :func:`damping_table`).

    Attributes
    ----------
    eigenvalues : numpy.ndarray
        Continuous-time eigenvalues (1/s), complex.
    freq_hz : numpy.ndarray
        Damped oscillation frequency ``|Im(lambda)| / (2 pi)`` in Hz.
    damping : numpy.ndarray
        Damping ratio ``-Re(lambda) / |lambda|`` (dimensionless; ``nan`` for ``lambda = 0``).
    """

    eigenvalues: np.ndarray
    freq_hz: np.ndarray
    damping: np.ndarray

    def __len__(self) -> int:
        return int(self.eigenvalues.size)

    def __str__(self) -> str:
        lines = [f"{'eigenvalue':>28s} {'freq (Hz)':>10s} {'damping':>9s}"]
        for lam, f, z in zip(self.eigenvalues, self.freq_hz, self.damping, strict=True):
            lines.append(f"{lam.real:13.5g} {lam.imag:+13.5g}j {f:10.4f} {z:9.4f}")
        return "\n".join(lines)


def damping_table(
    sys: control.StateSpace, *, positive_imag_only: bool = True, sort: str = "damping"
) -> DampingTable:
    """Eigenvalues, oscillation frequencies (Hz) and damping ratios of ``sys``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous- or discrete-time system (discrete eigenvalues are mapped with
        ``log(z)/dt``).
    positive_imag_only : bool, optional
        Keep one eigenvalue of each complex-conjugate pair (the one with ``Im >= 0``).
    sort : {"damping", "freq", "none"}, optional
        Sort by increasing damping ratio (least-damped first, ``nan`` last), by frequency, or
        not at all.

    Returns
    -------
    DampingTable
    """
    A = _ss_data(sys)[0]
    lam = np.linalg.eigvals(A).astype(complex) if A.size else np.zeros(0, complex)
    if _is_discrete(sys):
        dt = float(sys.dt) if sys.dt not in (None, True) else 1.0
        with np.errstate(divide="ignore"):
            lam = np.log(lam) / dt
    if positive_imag_only:
        lam = lam[lam.imag >= -1e-12 * np.maximum(1.0, np.abs(lam))]
    mag = np.abs(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(mag > 0.0, -lam.real / np.where(mag > 0, mag, 1.0), np.nan)
    freq = np.abs(lam.imag) / (2.0 * math.pi)
    if sort == "damping":
        order = np.lexsort((freq, np.where(np.isnan(zeta), np.inf, zeta)))
    elif sort == "freq":
        order = np.argsort(freq, kind="stable")
    elif sort == "none":
        order = np.arange(lam.size)
    else:
        raise ValueError(f"sort must be 'damping', 'freq' or 'none', not {sort!r}")
    return DampingTable(lam[order], freq[order], zeta[order])
