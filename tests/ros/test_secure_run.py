"""``wadc run --secure``: a lockstep run with every node on its enclave's credentials.

The nodes run under ``.venv-secure/bin/python``; without it the test is skipped loudly (or fails
if ``WADC_REQUIRE_SECURE_DDS=1``, as CI sets it), as in ``test_security``. Loopback only, a
fresh domain per run.
"""

from __future__ import annotations

import pytest

from wadc_ros import _security as S
from wadc_ros._orchestrate import run_scenario
from wadc_ros._recorder import read_recording

from .conftest import new_domain_id
from .test_nodes_core import write_controller, write_scenario
from .test_security import SECURE_PY, _require_secure_stack

pytestmark = [pytest.mark.dds, pytest.mark.slow]


def test_secured_lockstep_run_damps_like_plain(tmp_path):
    _require_secure_stack()
    ks = S.create_keystore(tmp_path / "keys")
    write_controller(tmp_path / "LL1.json")
    sc = write_scenario(tmp_path / "sec.toml", tmp_path / "LL1.json", 4.0, 0.05, 0.0)
    plain = run_scenario(sc, domain_id=new_domain_id())
    sec = run_scenario(
        sc, domain_id=new_domain_id(), secure=ks.root, secure_python=SECURE_PY, workdir=tmp_path
    )
    assert all(rc == 0 for rc in sec.returncodes.values()), sec.returncodes
    for name in ("grid_sim", "pmu", "controller"):
        log = (tmp_path / f"{name}.log").read_text()
        assert "error" not in log.lower(), log[-2000:]
    a, b = plain.results["grid_sim"], sec.results["grid_sim"]
    print(f"plain {plain.summary['oscillation']} secured {sec.summary['oscillation']}")
    assert b["commands_applied"] > 0.9 * len(b["t"])
    assert a["p"] == b["p"] and a["modulation"] == b["modulation"]  # lockstep: bit for bit
    assert sec.summary["oscillation"]["damping"] == pytest.approx(
        plain.summary["oscillation"]["damping"]
    )


def test_secured_run_records_through_the_recorder_enclave(tmp_path):
    """--secure --record: the recorder is a node of its own on /wadc/recorder, all topics kept."""
    _require_secure_stack()
    ks = S.create_keystore(tmp_path / "keys")
    ctrl = write_controller(tmp_path / "LL1.json")
    sc = write_scenario(tmp_path / "rec.toml", ctrl, 2.0, 0.0, 0.0)
    out = tmp_path / "sec.mcap"
    res = run_scenario(
        sc,
        record=out,
        domain_id=new_domain_id(),
        secure=ks.root,
        secure_python=SECURE_PY,
        workdir=tmp_path / "run",
    )
    assert all(rc == 0 for rc in res.returncodes.values()), res.returncodes
    assert set(res.returncodes) == {"recorder", "controller", "pmu", "grid_sim"}
    log = (tmp_path / "run" / "recorder.log").read_text()
    assert "recording" in log and "error" not in log.lower(), log[-2000:]
    rec = read_recording(out)
    steps = len(res.results["grid_sim"]["t"])
    # every step's raw phasors and command, every topic of the graph, nothing decoded wrong
    assert len(rec.on_topic("/wadc/grid/raw_phasors")) == steps
    assert len(rec.on_topic("/wadc/controller/command")) >= steps - 2
    assert {"/clock", "/wadc/pdc/aligned", "/wadc/controller/status"} <= set(rec.channels)
    assert rec.on_topic("/wadc/controller/command")[-1].decode().source == "LL1"
    assert {"rec.toml", "LL1.json"} <= set(rec.attachments)
    assert rec.metadata["scenario"]["clock"] == "lockstep"
    assert res.results["recorder"]["messages"] == len(rec.messages)
