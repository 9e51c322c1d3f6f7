"""Small-signal (modal) analysis: eigenvalues, mode shapes, participation, coherency.

References
----------
P. Kundur, "Power System Stability and Control," McGraw-Hill, 1994, ch. 12 (participation
factors, mode shapes). G. Rogers, "Power System Oscillations," Kluwer, 2000, ch. 2-3 (local and
interarea modes, coherency from mode shapes). J. H. Chow (ed.), "Power System Coherency and Model
Reduction," Springer, 2013 (slow coherency).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.cluster.hierarchy import fcluster, linkage

from wadc.grid._model import DynamicModel

ELECTROMECHANICAL_BAND_HZ = (0.1, 2.5)
SLOW_MODE_HZ = 1.1  # interarea modes lie below about 1 Hz (Zhang & Bose 2008, sec. I)


@dataclass(frozen=True)
class Mode:
    """One oscillatory electromechanical mode (the member of the pair with positive frequency).

    Attributes
    ----------
    index : int
        Column of the eigenvector matrices.
    eigenvalue : complex
        1/s.
    freq_hz, damping : float
        Damped frequency (Hz) and damping ratio (-).
    kind : str
        ``"interarea"`` or ``"local"``.
    participation : dict
        Rotor (angle plus speed) participation per generator, normalised to a largest value of 1.
    shape : dict
        Speed mode shape per generator (complex, largest magnitude 1 at angle 0).
    inter_group_share : float
        Share of the mode-shape energy in motion between coherent groups (0..1).
    """

    index: int
    eigenvalue: complex
    freq_hz: float
    damping: float
    kind: str
    participation: dict[str, float]
    shape: dict[str, complex]
    inter_group_share: float

    def to_dict(self) -> dict:
        return {
            "real": float(self.eigenvalue.real),
            "imag": float(self.eigenvalue.imag),
            "freq_hz": self.freq_hz,
            "damping": self.damping,
            "kind": self.kind,
            "inter_group_share": self.inter_group_share,
            "participation": {g: round(p, 6) for g, p in self.participation.items()},
            "shape": {
                g: {"mag": float(abs(s)), "angle_deg": float(np.degrees(np.angle(s)))}
                for g, s in self.shape.items()
            },
        }


@dataclass
class ModalAnalysis:
    """Eigen-analysis of a linear model.

    Attributes
    ----------
    eigenvalues : ndarray of complex
    right, left : ndarray of complex
        Right eigenvectors (columns) and left eigenvectors (rows), scaled so that
        ``left @ right = I``.
    participation : ndarray
        ``|right[k, i] * left[i, k]|``, each mode (column) normalised to sum 1.
    modes : list of Mode
        Electromechanical modes, slowest first.
    groups : list of list of str
        Coherent generator groups.
    """

    eigenvalues: np.ndarray
    right: np.ndarray
    left: np.ndarray
    participation: np.ndarray
    state_names: tuple[str, ...]
    modes: list[Mode] = field(default_factory=list)
    groups: list[list[str]] = field(default_factory=list)

    def interarea(self) -> list[Mode]:
        return [m for m in self.modes if m.kind == "interarea"]

    def to_dict(self) -> dict:
        return {"modes": [m.to_dict() for m in self.modes], "groups": self.groups}

    def table(self) -> str:
        """A readable table of the electromechanical modes and the coherent groups."""
        lines = [
            f"{'#':>2} {'real':>9} {'imag':>9} {'f (Hz)':>7} {'zeta (%)':>8}  {'kind':<9}  "
            "dominant generators (participation)"
        ]
        for k, m in enumerate(self.modes, start=1):
            top = sorted(m.participation.items(), key=lambda kv: -kv[1])[:4]
            dom = ", ".join(f"{g} {p:.2f}" for g, p in top if p >= 0.1)
            lines.append(
                f"{k:>2} {m.eigenvalue.real:9.4f} {m.eigenvalue.imag:9.4f} {m.freq_hz:7.3f} "
                f"{100 * m.damping:8.2f}  {m.kind:<9}  {dom}"
            )
        lines.append("")
        lines.append("coherent groups: " + "  ".join("(" + ", ".join(g) + ")" for g in self.groups))
        return "\n".join(lines)


def eig(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues, right eigenvectors (columns) and left eigenvectors (rows, ``W V = I``)."""
    w, vl, vr = sla.eig(a, left=True, right=True)
    left = vl.conj().T
    scale = np.sum(left * vr.T, axis=1)  # diag(left @ right)
    left = left / scale[:, None]
    return w, vr, left


def _rotor_rows(model: DynamicModel) -> tuple[np.ndarray, np.ndarray]:
    return model.layout.delta, model.layout.omega


def electromechanical_modes(
    w: np.ndarray, participation: np.ndarray, model: DynamicModel, min_share: float = 0.3
) -> list[int]:
    """Indices of the oscillatory modes in the electromechanical band with rotor participation."""
    d, o = _rotor_rows(model)
    f = w.imag / (2 * np.pi)
    lo, hi = ELECTROMECHANICAL_BAND_HZ
    share = participation[d].sum(axis=0) + participation[o].sum(axis=0)
    idx = [k for k in range(len(w)) if lo <= f[k] <= hi and share[k] >= min_share]
    return sorted(idx, key=lambda k: w[k].imag)


def coherent_groups(
    a: np.ndarray,
    model: DynamicModel,
    n_groups: int | None = None,
    slow_hz: float = SLOW_MODE_HZ,
) -> list[list[str]]:
    """Coherent generator groups from the phase of the slow modes' speed mode shapes.

    Generators that swing in phase in every slow mode form a group. The distance between two
    generators is the sum over the slow modes of ``|exp(j theta_i) - exp(j theta_j)|``, with
    ``theta`` the angle of the speed mode shape; groups are formed by average-linkage clustering.

    Parameters
    ----------
    a : ndarray
        State matrix.
    model : DynamicModel
        Supplies the state layout and generator names.
    n_groups : int, optional
        Number of groups. By default one more than the number of electromechanical modes below
        ``slow_hz`` (the slow, interarea modes), as in slow-coherency theory: r slow modes
        (counting the zero mode of the angle reference) give r groups.
    slow_hz : float
        Upper frequency (Hz) of the slow modes.
    """
    w, vr, left = eig(a)
    part = np.abs(vr * left.T)
    part /= part.sum(axis=0)
    em = electromechanical_modes(w, part, model)
    slow = [k for k in em if w[k].imag / (2 * np.pi) < slow_hz]
    if n_groups is None:
        n_groups = len(slow) + 1
    ng = model.ng
    n_groups = max(1, min(n_groups, ng))
    use = em[: max(n_groups - 1, 1)]
    if n_groups == 1 or not use:
        return [list(model.gen_names)]
    o = model.layout.omega
    phases = np.column_stack([np.exp(1j * np.angle(vr[o, k])) for k in use])
    dist = np.abs(phases[:, None, :] - phases[None, :, :]).sum(axis=2)
    tree = linkage(dist[np.triu_indices(ng, 1)], "average")
    labels = fcluster(tree, n_groups, "maxclust")
    groups = [[model.gen_names[i] for i in range(ng) if labels[i] == j] for j in np.unique(labels)]
    order = {g: k for k, g in enumerate(model.gen_names)}
    return sorted(groups, key=lambda grp: order[grp[0]])


def modal_analysis(
    a: np.ndarray,
    model: DynamicModel,
    groups: list[list[str]] | None = None,
    interarea_share: float = 0.5,
) -> ModalAnalysis:
    """Eigenvalues, eigenvectors, participation factors, mode shapes and mode classification.

    A mode is *interarea* when at least ``interarea_share`` of its speed-mode-shape energy is
    motion of the groups' centres of inertia against each other, and *local* otherwise (machines
    of one group swinging against each other, or one machine against its neighbours).

    Parameters
    ----------
    a : ndarray
        State matrix of the linearized model (``LinearModel.A``).
    model : DynamicModel
        The model it came from (state layout, generator names and inertias).
    groups : list of list of str, optional
        Coherent groups; found by :func:`coherent_groups` when omitted.
    interarea_share : float
        Classification threshold.
    """
    w, vr, left = eig(a)
    part = np.abs(vr * left.T)
    part /= part.sum(axis=0)
    if groups is None:
        groups = coherent_groups(a, model)
    d, o = _rotor_rows(model)
    names = model.gen_names
    gidx = [np.array([names.index(g) for g in grp]) for grp in groups]
    modes = []
    for k in electromechanical_modes(w, part, model):
        s = vr[o, k]
        s = s / s[np.argmax(np.abs(s))]
        coi = np.zeros_like(s)
        for gi in gidx:
            coi[gi] = np.sum(model.h[gi] * s[gi]) / np.sum(model.h[gi])
        total = np.sum(np.abs(s - s.mean()) ** 2)
        share = float(np.sum(np.abs(coi - coi.mean()) ** 2) / total) if total > 0 else 0.0
        rotor = part[d, k] + part[o, k]
        rotor = rotor / rotor.max()
        lam = complex(w[k])
        modes.append(
            Mode(
                index=int(k),
                eigenvalue=lam,
                freq_hz=float(lam.imag / (2 * np.pi)),
                damping=float(-lam.real / abs(lam)),
                kind="interarea" if share >= interarea_share else "local",
                participation={g: float(p) for g, p in zip(names, rotor, strict=True)},
                shape={g: complex(v) for g, v in zip(names, s, strict=True)},
                inter_group_share=min(share, 1.0),
            )
        )
    return ModalAnalysis(
        eigenvalues=w,
        right=vr,
        left=left,
        participation=part,
        state_names=model.layout.names,
        modes=modes,
        groups=[list(g) for g in groups],
    )
