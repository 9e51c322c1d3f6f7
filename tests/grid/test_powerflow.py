"""Power flow against PYPOWER's independent Newton solver on MATPOWER case39."""

from __future__ import annotations

import numpy as np
import pytest

from wadc.grid import PowerFlowDiverged, network_from_matpower, solve_power_flow

pypower = pytest.importorskip("pypower")


def _pypower_solution():
    from pypower.api import ppoption, runpf
    from pypower.case39 import case39

    res, ok = runpf(case39(), ppoption(VERBOSE=0, OUT_ALL=0, PF_TOL=1e-12))
    assert ok
    return res


@pytest.mark.parametrize("flat", [False, True])
def test_matches_pypower(ieee39, flat):
    ref = _pypower_solution()
    res = solve_power_flow(ieee39.network, flat_start=flat)
    # Our bus order is MATPOWER's; generators are in the paper's order (reversed).
    assert np.array_equal(ieee39.network.bus, ref["bus"][:, 0].astype(int))
    assert np.max(np.abs(res.vm - ref["bus"][:, 7])) < 1e-6
    assert np.max(np.abs(res.va_deg - ref["bus"][:, 8])) < 1e-4
    order = [list(ref["gen"][:, 0].astype(int)).index(b) for b in ieee39.network.gen_bus]
    assert np.max(np.abs(res.pg - ref["gen"][order, 1])) < 1e-4
    assert np.max(np.abs(res.qg - ref["gen"][order, 2])) < 1e-4
    if flat:
        assert res.iterations >= 3


def test_branch_flows_match_pypower(ieee39):
    ref = _pypower_solution()
    flows = solve_power_flow(ieee39.network).branch_flows()
    assert np.max(np.abs(flows["s_from"].real - ref["branch"][:, 13])) < 1e-4
    assert np.max(np.abs(flows["s_from"].imag - ref["branch"][:, 14])) < 1e-4
    assert np.max(np.abs(flows["s_to"].real - ref["branch"][:, 15])) < 1e-4


def test_totals_and_json(ieee39):
    doc = solve_power_flow(ieee39.network).to_dict()
    assert doc["totals"]["load_mw"] == pytest.approx(6254.23)
    assert doc["totals"]["generation_mw"] == pytest.approx(6297.87, abs=0.01)
    line = next(b for b in doc["branches"] if (b["from"], b["to"]) == (16, 17))
    assert line["p_from_mw"] == pytest.approx(224, abs=1)
    assert {"bus", "vm", "va_deg"} <= set(doc["buses"][0])


def test_divergence_names_iterations_mismatch_and_bus(ieee39):
    from pypower.case39 import case39

    c = case39()
    c["bus"][:, 2:4] *= 8.0  # far beyond the loadability limit
    net = network_from_matpower(c["baseMVA"], c["bus"], c["gen"], c["branch"])
    with pytest.raises(PowerFlowDiverged, match=r"did not converge in 15 iterations.*at bus \d+"):
        solve_power_flow(net, max_iter=15, flat_start=True)


def test_q_limits_switch_pv_to_pq(ieee39):
    res = solve_power_flow(ieee39.network, enforce_q_limits=True)
    net = res.net
    on_limit = (res.qg >= net.qmax - 1e-6) | (res.qg <= net.qmin + 1e-6)
    assert np.all((res.qg <= net.qmax + 1e-6) | (net.bus_type[net.gen_i] == 3))
    assert on_limit.any()  # G8 is below its Qmin in MATPOWER's solution


def test_islanding_outage_is_named(ieee39):
    from wadc.grid import NetworkIslanded

    net = ieee39.network
    k = net.branch_index(16, 19)  # feeds buses 19, 20, 33, 34 (G4, G5)
    with pytest.raises(NetworkIslanded, match=r"16-19 out of service: buses .*19.* with G4, G5"):
        solve_power_flow(net.with_branch_status(k, False))
