"""Communication delay in the design plant: Pade approximations on measured outputs or inputs.

A wide-area controller sees its measurements late (PMU reporting, PDC wait, network) and acts
late (command link). A design that ignores the delay loses phase at the interarea frequencies;
putting a rational approximation of ``exp(-s tau)`` into the design plant makes the synthesis
account for it.

References
----------
G. A. Baker and P. Graves-Morris, "Pade Approximants," Cambridge, 1996.
B. Chaudhuri, R. Majumder and B. C. Pal, "Wide-area measurement-based stabilizing control of
power system considering signal transmission delay," IEEE Trans. Power Systems 19(4), 2004.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np


def pade_delay(delay_s: float, order: int = 2) -> control.StateSpace:
    """Single-input, single-output Pade approximation of ``exp(-s delay_s)``.

    Parameters
    ----------
    delay_s : float
        Delay (s); zero gives a unit gain.
    order : int
        Order of numerator and denominator (2 keeps phase within 1 degree up to
        ``omega tau`` of about 1.5 rad).
    """
    if delay_s < 0:
        raise ValueError(f"delay_s must be non-negative, got {delay_s}")
    if delay_s == 0:
        return control.ss([], [], [], [[1.0]])
    num, den = control.pade(delay_s, order)
    return control.ss(control.tf(num, den))


def with_delay(
    sys: control.StateSpace,
    delay_s: float,
    *,
    on: str = "outputs",
    channels: Sequence[str] | None = None,
    order: int = 2,
) -> control.StateSpace:
    """Put a Pade-approximated delay on some outputs (measurements) or inputs (commands).

    Parameters
    ----------
    sys : StateSpace
        The plant, with labelled inputs and outputs.
    delay_s : float
        Delay (s) on each selected channel.
    on : {"outputs", "inputs"}
        Where the delay acts.
    channels : sequence of str, optional
        Labels of the delayed channels; all of them by default.
    order : int
        Pade order per channel.

    Returns
    -------
    StateSpace
        Same input and output labels; the delay states are appended and named
        ``delay_<channel>_<k>``.
    """
    if on not in ("outputs", "inputs"):
        raise ValueError(f"on must be 'outputs' or 'inputs', got {on!r}")
    labels = list(sys.output_labels if on == "outputs" else sys.input_labels)
    chosen = labels if channels is None else list(channels)
    unknown = [c for c in chosen if c not in labels]
    if unknown:
        raise KeyError(f"no {on[:-1]} named {', '.join(unknown)}; {on} are {labels}")
    d1 = pade_delay(delay_s, order)
    blocks = [d1 if lab in chosen else control.ss([], [], [], [[1.0]]) for lab in labels]
    a = _block_diag([np.atleast_2d(b.A) for b in blocks if b.nstates])
    n_d = a.shape[0]
    m = len(labels)
    bd = np.zeros((n_d, m))
    cd = np.zeros((m, n_d))
    dd = np.zeros((m, m))
    row = 0
    names = []
    for k, (lab, blk) in enumerate(zip(labels, blocks, strict=True)):
        ns = blk.nstates
        if ns:
            bd[row : row + ns, k] = np.asarray(blk.B).ravel()
            cd[k, row : row + ns] = np.asarray(blk.C).ravel()
            names += [f"delay_{lab}_{j + 1}" for j in range(ns)]
        dd[k, k] = float(np.asarray(blk.D).ravel()[0])
        row += ns
    delay = control.ss(a, bd, cd, dd) if n_d else control.ss([], [], [], dd)
    if on == "outputs":
        out = control.series(sys, delay)
    else:
        out = control.series(delay, sys)
    states = list(sys.state_labels) + names if on == "outputs" else names + list(sys.state_labels)
    return control.ss(
        out.A,
        out.B,
        out.C,
        out.D,
        states=states,
        inputs=list(sys.input_labels),
        outputs=list(sys.output_labels),
    )


def _block_diag(mats: list[np.ndarray]) -> np.ndarray:
    if not mats:
        return np.zeros((0, 0))
    import scipy.linalg as sla

    return sla.block_diag(*mats)
