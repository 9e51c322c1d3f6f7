"""Static network data: buses, branches and generator dispatch, and the bus admittance matrix.

The conventions are MATPOWER's (Zimmerman, Murillo-Sanchez & Thomas 2011): the pi model of a
branch with an ideal transformer at its from end, loads and shunts in MW/Mvar at 1 pu voltage.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from wadc.grid._errors import CaseError

PQ, PV, SLACK = 1, 2, 3
BUS_TYPE_CODES = {"PQ": PQ, "PV": PV, "slack": SLACK, "ref": SLACK}


@dataclass(frozen=True)
class Network:
    """A power network in MATPOWER conventions, with arrays indexed by row.

    Attributes
    ----------
    base_mva : float
        System base (MVA).
    bus : ndarray of int
        External bus numbers.
    bus_type : ndarray of int
        1 = PQ, 2 = PV, 3 = slack.
    pd, qd : ndarray
        Load (MW, Mvar).
    gs, bs : ndarray
        Shunt conductance and susceptance (MW, Mvar at 1 pu).
    vm0, va0_deg : ndarray
        Initial voltage magnitude (pu) and angle (deg).
    f, t : ndarray of int
        Branch from and to bus numbers (external).
    r, x, b : ndarray
        Branch series resistance, reactance and total charging (pu on the system base).
    ratio, shift_deg : ndarray
        Off-nominal tap ratio (0 = line, read as 1) and phase shift (deg).
    in_service : ndarray of bool
        Branch status.
    rate_a : ndarray
        Branch rating (MVA, 0 = unlimited).
    gen_bus : ndarray of int
        Bus number of each generator.
    pg, qg : ndarray
        Generator dispatch (MW, Mvar).
    vg : ndarray
        Generator voltage setpoint (pu).
    qmax, qmin : ndarray
        Generator reactive limits (Mvar).
    gen_on : ndarray of bool
        Generator status.
    gen_names : tuple of str
        Generator names.
    """

    base_mva: float
    bus: np.ndarray
    bus_type: np.ndarray
    pd: np.ndarray
    qd: np.ndarray
    gs: np.ndarray
    bs: np.ndarray
    vm0: np.ndarray
    va0_deg: np.ndarray
    f: np.ndarray
    t: np.ndarray
    r: np.ndarray
    x: np.ndarray
    b: np.ndarray
    ratio: np.ndarray
    shift_deg: np.ndarray
    in_service: np.ndarray
    rate_a: np.ndarray
    gen_bus: np.ndarray
    pg: np.ndarray
    qg: np.ndarray
    vg: np.ndarray
    qmax: np.ndarray
    qmin: np.ndarray
    gen_on: np.ndarray
    gen_names: tuple[str, ...]
    source: str = "<memory>"
    _index: dict[int, int] = field(default_factory=dict, repr=False, compare=False)
    _rows: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        index = {int(n): i for i, n in enumerate(self.bus)}
        if len(index) != len(self.bus):
            raise CaseError(f"{self.source}: buses: duplicate bus numbers")
        object.__setattr__(self, "_index", index)
        object.__setattr__(self, "_rows", {})
        for table, field_name, numbers in (
            ("branches", "from_bus", self.f),
            ("branches", "to_bus", self.t),
            ("generators", "bus", self.gen_bus),
        ):
            for row, n in enumerate(numbers):
                if int(n) not in index:
                    raise CaseError(
                        f"{self.source}: {table}: row {row + 1}: field {field_name}: "
                        f"unknown bus {int(n)}"
                    )
        for row, x in enumerate(self.x):
            if not np.isfinite(x) or x == 0.0:
                raise CaseError(
                    f"{self.source}: branches: row {row + 1}: field x_pu: "
                    f"value {x} (the series reactance must be non-zero)"
                )
        n_slack = int(np.sum(self.bus_type == SLACK))
        if n_slack != 1:
            raise CaseError(f"{self.source}: buses: field type: {n_slack} slack buses (need 1)")

    @property
    def n_bus(self) -> int:
        return len(self.bus)

    @property
    def n_branch(self) -> int:
        return len(self.f)

    def idx(self, bus_numbers: np.ndarray | int) -> np.ndarray:
        """Row indices of external bus numbers."""
        nums = np.atleast_1d(bus_numbers)
        return np.array([self._index[int(n)] for n in nums], dtype=int)

    def _cached_rows(self, key: str, numbers: np.ndarray) -> np.ndarray:
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows[key] = self.idx(numbers)
        return rows

    @property
    def fi(self) -> np.ndarray:
        """Bus rows of the branch from ends."""
        return self._cached_rows("f", self.f)

    @property
    def ti(self) -> np.ndarray:
        """Bus rows of the branch to ends."""
        return self._cached_rows("t", self.t)

    @property
    def gen_i(self) -> np.ndarray:
        """Bus rows of the generators."""
        return self._cached_rows("g", self.gen_bus)

    def branch_names(self) -> list[str]:
        """Names ``16_17`` of every branch, ``16_17_2`` for a second parallel branch."""
        seen: dict[tuple[int, int], int] = {}
        names = []
        for a, b in zip(self.f, self.t, strict=True):
            key = (int(a), int(b))
            seen[key] = seen.get(key, 0) + 1
            suffix = "" if seen[key] == 1 else f"_{seen[key]}"
            names.append(f"{key[0]}_{key[1]}{suffix}")
        return names

    def branch_index(self, from_bus: int, to_bus: int) -> int:
        """Row of the first in-service-or-not branch between two buses (either direction)."""
        for k, (a, b) in enumerate(zip(self.f, self.t, strict=True)):
            if {int(a), int(b)} == {int(from_bus), int(to_bus)}:
                return k
        raise KeyError(f"no branch between buses {from_bus} and {to_bus}")

    def with_branch_status(self, k: int, in_service: bool) -> Network:
        status = self.in_service.copy()
        status[k] = in_service
        return replace(self, in_service=status)

    def scaled(self, load_scale: np.ndarray | None = None, pg: np.ndarray | None = None) -> Network:
        """A copy with loads scaled bus by bus and/or a new generator dispatch (MW)."""
        out = self
        if load_scale is not None:
            out = replace(out, pd=self.pd * load_scale, qd=self.qd * load_scale)
        if pg is not None:
            out = replace(out, pg=np.asarray(pg, dtype=float))
        return out


def branch_admittances(net: Network) -> tuple[np.ndarray, ...]:
    """Per-branch two-port admittances ``(yff, yft, ytf, ytt)`` in pu (zero when out of service)."""
    ys = net.in_service / (net.r + 1j * net.x)
    bc = net.in_service * net.b
    tap = np.where(net.ratio == 0.0, 1.0, net.ratio) * np.exp(1j * np.deg2rad(net.shift_deg))
    ytt = ys + 1j * bc / 2
    yff = ytt / (tap * np.conj(tap))
    yft = -ys / np.conj(tap)
    ytf = -ys / tap
    return yff, yft, ytf, ytt


def make_ybus(net: Network) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """Bus admittance matrix and the branch from/to admittance matrices (MATPOWER ``makeYbus``).

    Returns
    -------
    ybus : csr_matrix, n_bus x n_bus
        Includes bus shunts but not loads.
    yf, yt : csr_matrix, n_branch x n_bus
        Branch current at the from (to) end: ``If = yf @ V``.
    """
    nb, nl = net.n_bus, net.n_branch
    yff, yft, ytf, ytt = branch_admittances(net)
    ysh = (net.gs + 1j * net.bs) / net.base_mva
    fi, ti = net.fi, net.ti
    rows = np.r_[np.arange(nl), np.arange(nl)]
    yf = sp.csr_matrix((np.r_[yff, yft], (rows, np.r_[fi, ti])), shape=(nl, nb))
    yt = sp.csr_matrix((np.r_[ytf, ytt], (rows, np.r_[fi, ti])), shape=(nl, nb))
    cf = sp.csr_matrix((np.ones(nl), (np.arange(nl), fi)), shape=(nl, nb))
    ct = sp.csr_matrix((np.ones(nl), (np.arange(nl), ti)), shape=(nl, nb))
    ybus = (cf.T @ yf + ct.T @ yt + sp.diags(ysh)).tocsr()
    return ybus, yf, yt


def network_from_matpower(
    base_mva: float,
    bus: np.ndarray,
    gen: np.ndarray,
    branch: np.ndarray,
    gen_names: list[str] | None = None,
    source: str = "<memory>",
) -> Network:
    """Build a :class:`Network` from MATPOWER ``bus``, ``gen`` and ``branch`` matrices."""
    bus = np.asarray(bus, dtype=float)
    gen = np.asarray(gen, dtype=float)
    branch = np.asarray(branch, dtype=float)
    names = gen_names or [f"gen{k + 1}_bus{int(b)}" for k, b in enumerate(gen[:, 0])]
    return Network(
        base_mva=float(base_mva),
        bus=bus[:, 0].astype(int),
        bus_type=bus[:, 1].astype(int),
        pd=bus[:, 2],
        qd=bus[:, 3],
        gs=bus[:, 4],
        bs=bus[:, 5],
        vm0=bus[:, 7],
        va0_deg=bus[:, 8],
        f=branch[:, 0].astype(int),
        t=branch[:, 1].astype(int),
        r=branch[:, 2],
        x=branch[:, 3],
        b=branch[:, 4],
        rate_a=branch[:, 5],
        ratio=branch[:, 8],
        shift_deg=branch[:, 9],
        in_service=branch[:, 10] > 0,
        gen_bus=gen[:, 0].astype(int),
        pg=gen[:, 1],
        qg=gen[:, 2],
        qmax=gen[:, 3],
        qmin=gen[:, 4],
        vg=gen[:, 5],
        gen_on=gen[:, 7] > 0,
        gen_names=tuple(names),
        source=source,
    )
