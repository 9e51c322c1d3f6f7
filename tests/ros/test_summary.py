"""Run summaries: the wall-clock latency breakdown and how it is printed."""

from __future__ import annotations

import pytest

from wadc_ros._summary import BREAKDOWN, latency_breakdown


def test_breakdown_orders_the_critical_path_and_skips_sparse_parts():
    results = {
        "pmu": {"wall_hop_in_s": [0.001] * 50, "wall_work_s": [0.002] * 5},  # 5: too few
        "controller": {"wall_hop_in_s": [0.003] * 49 + [0.010], "wall_work_s": []},
        "grid_sim": {"wall_hop_in_s": [0.0005] * 20},
    }
    b = latency_breakdown(results)
    assert list(b) == ["grid->pmu", "pmu->controller", "controller->grid"]
    assert b["grid->pmu"] == {"p50_s": pytest.approx(0.001), "p99_s": pytest.approx(0.001), "n": 50}
    assert b["pmu->controller"]["p50_s"] == pytest.approx(0.003)
    assert b["pmu->controller"]["p99_s"] > 0.003  # the one slow sample shows at p99
    assert [p for p, _n, _k in BREAKDOWN][0] == "grid->pmu"
    assert latency_breakdown({"grid_sim": {}}) == {}  # lockstep runs record none
