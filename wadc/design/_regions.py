"""LMI regions for regional pole placement (Chilali & Gahinet 1996).

An LMI region is ``D = {z in C : f_D(z) = L + z M + conj(z) M^T < 0}`` with ``L`` real
symmetric and ``M`` real; ``< 0`` means negative definite. A real matrix ``A`` has all its
eigenvalues in ``D`` iff there is ``X > 0`` with ``[l_ij X + m_ij A X + m_ji X A^T]_ij < 0``,
i.e. ``kron(L, X) + kron(M, A X) + kron(M^T, X A^T) < 0``.

References
----------
.. [1] M. Chilali and P. Gahinet, "H-infinity design with pole placement constraints: an LMI
   approach", IEEE Trans. Automatic Control, 41(3):358-367, 1996.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

__all__ = [
    "LmiRegion",
    "half_plane",
    "left_bound",
    "cone",
    "disk",
    "intersect",
    "region_margin",
    "region_contains",
]


@dataclass(frozen=True)
class LmiRegion:
    """LMI region ``{z : L + z M + conj(z) M^T < 0}`` (Chilali & Gahinet 1996).

    Parameters
    ----------
    L : numpy.ndarray
        Real symmetric ``(d, d)`` matrix.
    M : numpy.ndarray
        Real ``(d, d)`` matrix.
    name : str
        Human-readable description, used in error messages and reports.
    """

    L: np.ndarray
    M: np.ndarray
    name: str = field(default="region")

    def __post_init__(self) -> None:
        L = np.atleast_2d(np.asarray(self.L, dtype=float))
        M = np.atleast_2d(np.asarray(self.M, dtype=float))
        if L.shape != M.shape or L.shape[0] != L.shape[1]:
            raise ValueError(f"L and M must be square of the same size, got {L.shape}, {M.shape}")
        if not np.allclose(L, L.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(L).max()))):
            raise ValueError("L must be symmetric")
        L.setflags(write=False)
        M.setflags(write=False)
        object.__setattr__(self, "L", L)
        object.__setattr__(self, "M", M)

    @property
    def order(self) -> int:
        """Size ``d`` of the characteristic function (number of rows of ``L``)."""
        return int(self.L.shape[0])

    def characteristic(self, z: complex) -> np.ndarray:
        """Hermitian matrix ``f_D(z) = L + z M + conj(z) M^T``."""
        z = complex(z)
        return self.L + z * self.M + np.conj(z) * self.M.T

    def __contains__(self, z: complex) -> bool:
        return bool(region_contains(self, z))


def half_plane(alpha: float) -> LmiRegion:
    """Half-plane ``Re z < -alpha`` (minimum decay rate ``alpha`` in 1/s).

    ``L = 2 alpha``, ``M = 1``.
    """
    return LmiRegion(np.array([[2.0 * alpha]]), np.array([[1.0]]), f"Re z < {-alpha:g}")


def left_bound(beta: float) -> LmiRegion:
    """Half-plane ``Re z > -beta`` (poles not faster than ``beta`` in 1/s).

    ``L = -2 beta``, ``M = -1``; limits the controller gain (Zhang & Bose 2008, Fig. 3).
    """
    return LmiRegion(np.array([[-2.0 * beta]]), np.array([[-1.0]]), f"Re z > {-beta:g}")


def cone(zeta_min: float) -> LmiRegion:
    """Conic sector of damping ratio greater than ``zeta_min``, apex at the origin.

    With ``theta = arccos(zeta_min)``: ``L = 0``,
    ``M = [[sin theta, -cos theta], [cos theta, sin theta]]``. The region is open: it excludes
    the origin and requires ``Re z < 0``.
    """
    if not 0.0 <= zeta_min < 1.0:
        raise ValueError(f"zeta_min must be in [0, 1), got {zeta_min}")
    th = math.acos(zeta_min)
    s, c = math.sin(th), math.cos(th)
    return LmiRegion(np.zeros((2, 2)), np.array([[s, -c], [c, s]]), f"damping > {zeta_min:g}")


def disk(center: float, radius: float) -> LmiRegion:
    """Open disk ``|z - center| < radius`` with a real ``center`` (1/s).

    ``L = [[-r, -c], [-c, -r]]``, ``M = [[0, 1], [0, 0]]``.
    """
    if radius <= 0.0:
        raise ValueError("radius must be positive")
    c, r = float(center), float(radius)
    return LmiRegion(
        np.array([[-r, -c], [-c, -r]]),
        np.array([[0.0, 1.0], [0.0, 0.0]]),
        f"|z - ({c:g})| < {r:g}",
    )


def intersect(*regions: LmiRegion) -> LmiRegion:
    """Intersection of LMI regions (block-diagonal ``L`` and ``M``)."""
    if not regions:
        raise ValueError("need at least one region")
    return LmiRegion(
        sla.block_diag(*(r.L for r in regions)),
        sla.block_diag(*(r.M for r in regions)),
        " and ".join(r.name for r in regions),
    )


def region_margin(region: LmiRegion | Sequence[LmiRegion], z) -> np.ndarray | float:
    """Largest eigenvalue of the characteristic function at ``z`` (negative inside).

    Parameters
    ----------
    region : LmiRegion or sequence of LmiRegion
        A region, or several (their intersection: the maximum over the regions is returned).
    z : complex or array_like of complex
        Point(s) of the complex plane (1/s).

    Returns
    -------
    float or numpy.ndarray
        ``max eig f_D(z)``; ``< 0`` means ``z`` is inside. Same shape as ``z``.
    """
    regions = [region] if isinstance(region, LmiRegion) else list(region)
    zs = np.asarray(z, dtype=complex)
    out = np.full(zs.shape, -np.inf)
    for reg in regions:
        flat = [np.linalg.eigvalsh(reg.characteristic(zz)).max() for zz in zs.ravel()]
        out = np.maximum(out, np.asarray(flat, dtype=float).reshape(zs.shape))
    return float(out) if out.ndim == 0 else out


def region_contains(region: LmiRegion | Sequence[LmiRegion], z, *, tol: float = 0.0):
    """Whether ``z`` lies in the region (evaluates the characteristic function).

    Parameters
    ----------
    region : LmiRegion or sequence of LmiRegion
        A region or several regions (intersection).
    z : complex or array_like of complex
        Point(s) to test, e.g. closed-loop poles (1/s).
    tol : float, optional
        ``z`` is inside if ``max eig f_D(z) < -tol``. A negative ``tol`` accepts points up to
        ``|tol|`` outside (in units of the characteristic function).

    Returns
    -------
    bool or numpy.ndarray of bool
        A bool for a scalar ``z``, a boolean array of the shape of ``z`` otherwise.
    """
    m = region_margin(region, z)
    if isinstance(m, float):
        return bool(m < -tol)
    return m < -tol
