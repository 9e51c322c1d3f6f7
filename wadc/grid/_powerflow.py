"""Newton-Raphson AC power flow in polar coordinates on sparse matrices.

References
----------
W. F. Tinney and C. E. Hart, "Power flow solution by Newton's method," IEEE Trans. PAS, 1967.
R. D. Zimmerman et al., "MATPOWER," IEEE Trans. Power Systems 26(1), 2011 (``newtonpf``,
``dSbus_dV``): the same formulation, so results agree to solver tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from wadc.grid._network import PQ, PV, SLACK, Network, make_ybus


class PowerFlowDiverged(RuntimeError):
    """Raised when Newton-Raphson does not converge; the message names the worst bus."""


class NetworkIslanded(ValueError):
    """Raised when the in-service branches split the network into several islands."""


def islands(net: Network) -> list[np.ndarray]:
    """Bus rows of each connected part of the network (in-service branches), largest first."""
    from scipy.sparse.csgraph import connected_components

    on = net.in_service
    graph = sp.csr_matrix(
        (np.ones(int(on.sum())), (net.fi[on], net.ti[on])), shape=(net.n_bus, net.n_bus)
    )
    n, labels = connected_components(graph, directed=False)
    parts = [np.flatnonzero(labels == k) for k in range(n)]
    return sorted(parts, key=len, reverse=True)


def check_connected(net: Network) -> None:
    """Raise :class:`NetworkIslanded` naming the buses and generators cut off, if any."""
    parts = islands(net)
    if len(parts) == 1:
        return
    out = []
    for rows in parts[1:]:
        buses = [int(b) for b in net.bus[rows]]
        gens = [g for g, b in zip(net.gen_names, net.gen_bus, strict=True) if int(b) in buses]
        out.append(f"buses {buses}" + (f" with {', '.join(gens)}" if gens else ""))
    off = [f"{a}-{b}" for a, b, on in zip(net.f, net.t, net.in_service, strict=True) if not on]
    raise NetworkIslanded(
        f"{net.source}: the network splits into {len(parts)} islands with branch(es) "
        f"{', '.join(off) or 'none'} out of service: " + "; ".join(out) + " cut off"
    )


@dataclass(frozen=True)
class PowerFlowResult:
    """Solved operating point.

    Attributes
    ----------
    net : Network
        The network solved (bus types after any Q-limit switching).
    v : ndarray of complex
        Bus voltage phasors (pu).
    pg, qg : ndarray
        Generator active and reactive output (MW, Mvar).
    iterations : int
        Newton iterations used.
    max_mismatch : float
        Largest power mismatch at the solution (pu).
    """

    net: Network
    v: np.ndarray
    pg: np.ndarray
    qg: np.ndarray
    iterations: int
    max_mismatch: float

    @property
    def vm(self) -> np.ndarray:
        return np.abs(self.v)

    @property
    def va_deg(self) -> np.ndarray:
        return np.rad2deg(np.angle(self.v))

    def branch_flows(self) -> dict[str, np.ndarray]:
        """Complex power at both branch ends (MW + j Mvar) and current magnitudes (pu)."""
        _, yf, yt = make_ybus(self.net)
        i_f, i_t = yf @ self.v, yt @ self.v
        s_f = self.v[self.net.fi] * np.conj(i_f) * self.net.base_mva
        s_t = self.v[self.net.ti] * np.conj(i_t) * self.net.base_mva
        return {"s_from": s_f, "s_to": s_t, "i_from": np.abs(i_f), "i_to": np.abs(i_t)}

    def to_dict(self) -> dict:
        """The JSON document printed by ``wadc powerflow --json``."""
        net = self.net
        flows = self.branch_flows()
        buses = [
            {"bus": int(n), "vm": float(vm), "va_deg": float(va)}
            for n, vm, va in zip(net.bus, self.vm, self.va_deg, strict=True)
        ]
        branches = [
            {
                "from": int(a),
                "to": int(b),
                "in_service": bool(on),
                "p_from_mw": float(sf.real),
                "q_from_mvar": float(sf.imag),
                "p_to_mw": float(st.real),
                "q_to_mvar": float(st.imag),
            }
            for a, b, on, sf, st in zip(
                net.f, net.t, net.in_service, flows["s_from"], flows["s_to"], strict=True
            )
        ]
        generators = [
            {"name": name, "bus": int(b), "pg_mw": float(p), "qg_mvar": float(q)}
            for name, b, p, q in zip(net.gen_names, net.gen_bus, self.pg, self.qg, strict=True)
        ]
        losses = flows["s_from"] + flows["s_to"]
        return {
            "converged": True,
            "iterations": self.iterations,
            "max_mismatch_pu": self.max_mismatch,
            "buses": buses,
            "branches": branches,
            "generators": generators,
            "totals": {
                "generation_mw": float(self.pg.sum()),
                "generation_mvar": float(self.qg.sum()),
                "load_mw": float(net.pd.sum()),
                "load_mvar": float(net.qd.sum()),
                "losses_mw": float(losses.real.sum()),
                "losses_mvar": float(losses.imag.sum()),
            },
        }


def _dsbus_dv(ybus: sp.csr_matrix, v: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Partial derivatives of bus injections w.r.t. voltage magnitude and angle (MATPOWER)."""
    ibus = ybus @ v
    diag_v = sp.diags(v)
    diag_i = sp.diags(ibus)
    diag_vn = sp.diags(v / np.abs(v))
    ds_dvm = diag_v @ np.conj(ybus @ diag_vn) + np.conj(diag_i) @ diag_vn
    ds_dva = 1j * diag_v @ np.conj(diag_i - ybus @ diag_v)
    return ds_dvm, ds_dva


def _newton(
    net: Network, ybus: sp.csr_matrix, sbus: np.ndarray, v0: np.ndarray, tol: float, max_iter: int
) -> tuple[np.ndarray, int, float]:
    pv = np.flatnonzero(net.bus_type == PV)
    pq = np.flatnonzero(net.bus_type == PQ)
    pvpq = np.r_[pv, pq]
    v = v0.copy()

    def mismatch(v: np.ndarray) -> np.ndarray:
        return v * np.conj(ybus @ v) - sbus

    mis = mismatch(v)
    f = np.r_[mis[pvpq].real, mis[pq].imag]
    for it in range(max_iter + 1):
        worst = int(np.argmax(np.abs(f))) if f.size else 0
        if not f.size or np.abs(f[worst]) < tol:
            return v, it, float(np.abs(f).max(initial=0.0))
        if it == max_iter:
            break
        ds_dvm, ds_dva = _dsbus_dv(ybus, v)
        jac = sp.bmat(
            [
                [ds_dva[pvpq][:, pvpq].real, ds_dvm[pvpq][:, pq].real],
                [ds_dva[pq][:, pvpq].imag, ds_dvm[pq][:, pq].imag],
            ],
            format="csc",
        )
        dx = spla.spsolve(jac, -f)
        va = np.angle(v)
        vm = np.abs(v)
        va[pvpq] += dx[: len(pvpq)]
        vm[pq] += dx[len(pvpq) :]
        v = vm * np.exp(1j * va)
        mis = mismatch(v)
        f = np.r_[mis[pvpq].real, mis[pq].imag]
        if not np.all(np.isfinite(f)):
            break
    finite = np.where(np.isfinite(f), np.abs(f), np.inf)
    worst = int(np.argmax(finite))
    bus_of = pvpq[worst] if worst < len(pvpq) else pq[worst - len(pvpq)]
    kind = "P" if worst < len(pvpq) else "Q"
    raise PowerFlowDiverged(
        f"{net.source}: Newton-Raphson power flow did not converge in {max_iter} iterations; "
        f"largest mismatch {np.abs(f[worst]):.3e} pu ({kind}) at bus {int(net.bus[bus_of])}"
    )


def solve_power_flow(
    net: Network,
    *,
    tol: float = 1e-10,
    max_iter: int = 20,
    enforce_q_limits: bool = False,
    flat_start: bool = False,
) -> PowerFlowResult:
    """Solve the AC power flow by Newton-Raphson.

    Parameters
    ----------
    net : Network
        Network and dispatch. One slack bus; PV buses take their voltage from the generators.
    tol : float
        Convergence tolerance on the largest active/reactive mismatch (pu).
    max_iter : int
        Iteration limit.
    enforce_q_limits : bool
        Turn PV buses whose generators exceed their reactive limits into PQ buses, one pass at a
        time
        (MATPOWER's ``ENFORCE_Q_LIMS = 1``), and solve again.
    flat_start : bool
        Start from 1 pu / 0 deg instead of the case's voltages.

    Returns
    -------
    PowerFlowResult

    Raises
    ------
    PowerFlowDiverged
        With the iteration count, the largest mismatch and its bus.
    """
    check_connected(net)
    on = net.gen_on
    gi = net.gen_i
    for _ in range(net.n_bus + 1):
        ybus, _, _ = make_ybus(net)
        sg = np.zeros(net.n_bus, dtype=complex)
        np.add.at(sg, gi[on], (net.pg[on] + 1j * net.qg[on]) / net.base_mva)
        sbus = sg - (net.pd + 1j * net.qd) / net.base_mva
        if flat_start:
            v0 = np.ones(net.n_bus, dtype=complex)
        else:
            v0 = net.vm0 * np.exp(1j * np.deg2rad(net.va0_deg))
        # Generator setpoints fix |V| at PV and slack buses.
        controlled = np.isin(net.bus_type, (PV, SLACK))
        for k in np.flatnonzero(on):
            if controlled[gi[k]]:
                v0[gi[k]] = net.vg[k] * v0[gi[k]] / abs(v0[gi[k]])
        v, iters, mis = _newton(net, ybus, sbus, v0, tol, max_iter)
        pg, qg = _generator_outputs(net, ybus, v)
        if not enforce_q_limits:
            break
        outside = (qg > net.qmax + 1e-6) | (qg < net.qmin - 1e-6)
        over = on & (net.bus_type[gi] == PV) & outside
        if not over.any():
            break
        from dataclasses import replace

        types = net.bus_type.copy()
        qfix = net.qg.copy()
        qfix[over] = np.clip(qg[over], net.qmin[over], net.qmax[over])
        types[gi[over]] = PQ
        net = replace(net, bus_type=types, qg=qfix)
    return PowerFlowResult(net=net, v=v, pg=pg, qg=qg, iterations=iters, max_mismatch=mis)


def _generator_outputs(
    net: Network, ybus: sp.csr_matrix, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Generator P and Q (MW, Mvar) at the solution; slack P and PV-bus Q shared equally."""
    s_inj = v * np.conj(ybus @ v) * net.base_mva + (net.pd + 1j * net.qd)
    pg, qg = net.pg.astype(float).copy(), net.qg.astype(float).copy()
    gi = net.gen_i
    on = net.gen_on
    for bus_row in np.unique(gi[on]):
        here = np.flatnonzero(on & (gi == bus_row))
        if net.bus_type[bus_row] == SLACK:
            pg[here] = s_inj[bus_row].real / len(here)
        if net.bus_type[bus_row] in (PV, SLACK):
            qg[here] = s_inj[bus_row].imag / len(here)
    pg[~on] = 0.0
    qg[~on] = 0.0
    return pg, qg
