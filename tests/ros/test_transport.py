"""ROS 2 wire conventions over Cyclone DDS on loopback: names, QoS, discovery info, pub/sub."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest
from cyclonedds.builtin import (
    BuiltinDataReader,
    BuiltinTopicDcpsParticipant,
    BuiltinTopicDcpsPublication,
)
from cyclonedds.domain import DomainParticipant
from cyclonedds.qos import Policy
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from wadc_ros import _msgs as M
from wadc_ros import _transport as T

from .conftest import LOOPBACK_CONFIG, REPO, assert_loopback_only


def _frame(seq: int) -> M.PhasorFrame:
    return M.PhasorFrame(
        header=M.Header(stamp=M.stamp_from_ns(1_000_000_000 + seq * 20_000_000), frame_id="PMU3"),
        pmu_id=3,
        bus=16,
        voltage_magnitude=1.01,
        voltage_angle=-0.25,
        frequency=60.0 - 0.001 * seq,
        rocof=-0.02,
        line_names=["16_17", "16_19", "15_16"],
        current_magnitude=[1.2, -0.0, 3.4],
        current_angle=[-1.5, 0.2, 3.1],
        seq=seq,
    )


def _until(pred, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


# --------------------------------------------------------------------------------------------
# Without DDS
# --------------------------------------------------------------------------------------------
def test_topic_names():
    assert T.resolve_topic_name("/a/b") == "/a/b"
    assert T.resolve_topic_name("pmu/3", "/wadc") == "/wadc/pmu/3"
    assert T.resolve_topic_name("pmu", "/") == "/pmu"
    assert T.resolve_topic_name("~/status", "/wadc", "ctrl") == "/wadc/ctrl/status"
    assert T.dds_topic_name("/a/b") == "rt/a/b"
    for bad in ("", "a//b", "a/", "1a", "a b"):
        with pytest.raises(ValueError):
            T.resolve_topic_name(bad)
    with pytest.raises(ValueError):
        T.dds_topic_name("a/b")


def test_qos_profiles():
    q = T.SENSOR_DATA.to_dds()
    assert q[Policy.History] == Policy.History.KeepLast(5)
    assert q[Policy.Reliability] == Policy.Reliability.BestEffort
    assert q[Policy.Durability] == Policy.Durability.Volatile
    q = T.RELIABLE_DEFAULT.to_dds(b"typehash=x;")
    assert q[Policy.History] == Policy.History.KeepLast(10)
    assert isinstance(q[Policy.Reliability], Policy.Reliability.Reliable)
    assert q[Policy.Userdata] == Policy.Userdata(b"typehash=x;")
    q = T.CLOCK.to_dds()
    assert q[Policy.History] == Policy.History.KeepLast(1)
    assert q[Policy.Reliability] == Policy.Reliability.BestEffort
    q = T.DISCOVERY_INFO.to_dds()
    assert q[Policy.History] == Policy.History.KeepLast(1)
    assert q[Policy.Durability] == Policy.Durability.TransientLocal
    for prof in (T.SENSOR_DATA, T.RELIABLE_DEFAULT, T.CLOCK, T.DISCOVERY_INFO):
        rep = prof.to_dds()[Policy.DataRepresentation]
        assert rep.use_cdrv0_representation and not rep.use_xcdrv2_representation
    q = T.QosProfile(deadline_s=0.1, lifespan_s=0.5).to_dds(writer=False)
    assert q[Policy.Deadline] == Policy.Deadline(100_000_000)
    assert Policy.Lifespan not in q


def test_config_in_force_is_loopback_only(monkeypatch):
    assert os.environ["CYCLONEDDS_URI"] == LOOPBACK_CONFIG.as_uri()
    assert_loopback_only(T.config_in_force())
    monkeypatch.delenv("CYCLONEDDS_URI")
    assert T.config_in_force() == T.LOOPBACK_CONFIG.read_text()
    assert_loopback_only(T.config_in_force())


# --------------------------------------------------------------------------------------------
# DDS in one process
# --------------------------------------------------------------------------------------------
@pytest.mark.dds
@pytest.mark.timeout(30)
def test_pubsub_in_process(dds_domain, topic_prefix):
    with (
        T.Participant(dds_domain, "pmu_3", namespace=topic_prefix) as pmu,
        T.Participant(dds_domain, "pdc", namespace=topic_prefix) as pdc,
    ):
        assert_loopback_only(pmu.config_xml)
        pub = pmu.create_publisher("pmu/3", M.PhasorFrame, T.SENSOR_DATA)
        assert pub.topic == f"{topic_prefix}/pmu/3"
        assert pub.dds_topic == f"rt{topic_prefix}/pmu/3"
        got: list = []
        sub = pdc.create_subscription(
            f"{topic_prefix}/pmu/3", M.PhasorFrame, T.SENSOR_DATA, callback=got.append
        )
        raw = pdc.create_subscription("pmu/3", "wadc_interfaces/msg/PhasorFrame", T.SENSOR_DATA)
        assert pub.wait_for_subscribers(2) and sub.wait_for_publishers(1)
        for i in range(4):
            pub.publish(_frame(i), timestamp_ns=1_000 + i)
        assert _until(lambda: (pdc.spin_once(0.2), len(got))[1] >= 4)
        assert got == [_frame(i) for i in range(4)]
        samples = []
        assert _until(lambda: samples.extend(raw.take_raw()) or len(samples) >= 4)
        for i, s in enumerate(samples):
            wire = M.to_cdr(_frame(i))
            assert s.data == wire + b"\0" * (-len(wire) % 4)  # padded to 4 on the wire
            assert s.source_timestamp_ns == 1_000 + i
        # re-publishing recorded bytes gives the same bytes and message
        pub.publish_raw(samples[0].data)
        again = []
        assert _until(lambda: again.extend(raw.take_raw()) or bool(again))
        assert again[0].data == samples[0].data
        with pytest.raises(ValueError):
            pub.publish_raw(b"\x00\x07\x00\x00")
        # reliable default profile
        cmd_pub = pdc.create_publisher("exciter_command", M.ExciterCommand)
        cmd_sub = pmu.create_subscription(f"{topic_prefix}/exciter_command", M.ExciterCommand)
        assert cmd_pub.wait_for_subscribers(1)
        cmd = M.ExciterCommand(generators=["G3", "G7"], values=[0.01, -0.02], seq=1, source="C1")
        cmd_pub.publish(cmd)
        assert cmd_sub.wait(5.0)
        assert cmd_sub.take() == [cmd]


@pytest.mark.dds
@pytest.mark.timeout(30)
def test_qos_semantics(dds_domain, topic_prefix):
    with T.Participant(dds_domain, "qos", namespace=topic_prefix) as node:
        # a best-effort writer does not match a reliable reader (ROS semantics)
        pub = node.create_publisher("be", M.LinkStats, T.SENSOR_DATA)
        node.create_subscription("be", M.LinkStats, T.RELIABLE_DEFAULT)
        assert not pub.wait_for_subscribers(1, timeout_s=0.3)
        # deadline: a missing measurement is reported
        pub2 = node.create_publisher("dl", M.LinkStats, T.QosProfile(depth=5, deadline_s=0.05))
        sub2 = node.create_subscription("dl", M.LinkStats, T.QosProfile(depth=5, deadline_s=0.05))
        assert pub2.wait_for_subscribers(1)
        pub2.publish(M.LinkStats(link="a->b"))
        assert _until(lambda: sub2.deadline_missed_count >= 2, 3.0)


@pytest.mark.dds
@pytest.mark.timeout(30)
def test_wire_facts_and_discovery_info(dds_domain, topic_prefix):
    with T.Participant(dds_domain, "controller", namespace=topic_prefix) as node:
        pub = node.create_publisher("cmd", M.ExciterCommand)
        sub = node.create_subscription("pdc", M.PdcFrame, T.SENSOR_DATA)
        # an independent plain cyclonedds participant on the same (loopback) domain
        dp = DomainParticipant(dds_domain)
        parts = BuiltinDataReader(dp, BuiltinTopicDcpsParticipant)
        pubs = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
        info_reader = DataReader(
            dp,
            Topic(dp, "ros_discovery_info", M.ParticipantEntitiesInfo),
            qos=T.QosProfile(depth=50, transient_local=True).to_dds(),
        )
        found: dict = {}

        def scan() -> bool:
            for p in parts.take(50):
                found.setdefault("parts", {})[p.key.bytes] = p
            for e in pubs.take(50):
                found.setdefault("pubs", {})[e.topic_name] = e
            return node.gid in found.get("parts", {}) and {
                pub.dds_topic,
                "ros_discovery_info",
            } <= set(found.get("pubs", {}))

        assert _until(scan)
        p = found["parts"][node.gid]
        assert p.qos[Policy.Userdata].data == b"enclave=/;"
        e = found["pubs"][pub.dds_topic]
        assert e.topic_name == f"rt{topic_prefix}/cmd"
        assert e.type_name == "wadc_interfaces::msg::dds_::ExciterCommand_"
        assert e.key.bytes == pub.gid
        assert e.qos[Policy.Userdata].data == (
            f"typehash={M.type_hash(M.ExciterCommand)};".encode()
        )
        assert e.qos[Policy.DataRepresentation].use_cdrv0_representation
        assert not e.qos[Policy.DataRepresentation].use_xcdrv2_representation
        d = found["pubs"]["ros_discovery_info"]
        assert d.type_name == "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
        assert d.qos[Policy.Durability] == Policy.Durability.TransientLocal
        assert d.qos[Policy.History] == Policy.History.KeepLast(1)
        assert isinstance(d.qos[Policy.Reliability], Policy.Reliability.Reliable)

        # the latest ParticipantEntitiesInfo lists the node with its reader and writer gids
        latest = []
        assert _until(lambda: latest.extend(info_reader.take(50)) or bool(latest))
        time.sleep(0.1)
        latest.extend(info_reader.take(50))
        info = [s for s in latest if bytes(s.gid.data) == node.gid][-1]
        (ninfo,) = info.node_entities_info_seq
        assert (ninfo.node_namespace, ninfo.node_name) == (topic_prefix, "controller")
        assert [bytes(g.data) for g in ninfo.writer_gid_seq] == [pub.gid]
        assert [bytes(g.data) for g in ninfo.reader_gid_seq] == [sub.gid]
        # ... and decodes identically with rosbags from the bytes
        blob = M.to_cdr(info)
        rb = M.TYPESTORE.deserialize_cdr(blob, "rmw_dds_common/msg/ParticipantEntitiesInfo")
        assert bytes(rb.gid.data) == node.gid
        assert rb.node_entities_info_seq[0].node_name == "controller"

        nodes = node.discovered_nodes(2.0, expect=[f"{topic_prefix}/controller"])
        assert [n.fully_qualified_name for n in nodes] == [f"{topic_prefix}/controller"]
        node.destroy(sub)
        assert node.graph_info().node_entities_info_seq[0].reader_gid_seq == []


@pytest.mark.dds
@pytest.mark.timeout(30)
def test_explicit_domain_config_without_env(monkeypatch, dds_domain, topic_prefix):
    monkeypatch.delenv("CYCLONEDDS_URI")
    with (
        T.Participant(dds_domain, "a", namespace=topic_prefix) as a,
        T.Participant(dds_domain, "b", namespace=topic_prefix) as b,
    ):
        assert a.config_xml == T.LOOPBACK_CONFIG.read_text()
        assert_loopback_only(b.config_xml)
        pub = a.create_publisher("x", M.Clock, T.CLOCK)
        sub = b.create_subscription("x", M.Clock, T.CLOCK)
        assert pub.wait_for_subscribers(1)
        pub.publish(M.Clock(clock=M.Time(sec=5, nanosec=7)))
        assert sub.wait(5.0)
        assert sub.take()[0].clock == M.Time(sec=5, nanosec=7)
    assert dds_domain not in T._DOMAINS


# --------------------------------------------------------------------------------------------
# DDS across processes
# --------------------------------------------------------------------------------------------
_CHILD = textwrap.dedent(
    """
    import sys, time
    from wadc_ros import _msgs as M, _transport as T
    from conftest_check import check
    domain, ns = int(sys.argv[1]), sys.argv[2]
    with T.Participant(domain, "child_controller", namespace=ns) as node:
        check(node.config_xml)
        pub = node.create_publisher("cmd", M.ExciterCommand)
        sub = node.create_subscription("ack", M.LinkStats)
        if not pub.wait_for_subscribers(1, 10.0):
            sys.exit(3)
        for i in range(5):
            pub.publish(M.ExciterCommand(generators=["G3"], values=[-0.5 * i], seq=i, source="c"))
        if not sub.wait(10.0):
            sys.exit(4)
        print("ack", sub.take()[0].link, flush=True)
    """
)


@pytest.mark.dds
@pytest.mark.timeout(40)
def test_pubsub_with_subprocess(dds_domain, topic_prefix, tmp_path):
    (tmp_path / "conftest_check.py").write_text(
        "import xml.etree.ElementTree as ET\n"
        "def check(xml):\n"
        "    root = ET.fromstring(xml)\n"
        "    ns = {'c': 'https://cdds.io/config'}\n"
        "    assert root.find('.//c:AllowMulticast', ns).text.strip() == 'false'\n"
        "    assert root.find('.//c:NetworkInterface', ns).get('address') == '127.0.0.1'\n"
    )
    env = dict(os.environ)
    env["CYCLONEDDS_URI"] = LOOPBACK_CONFIG.as_uri()
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(REPO), env.get("PYTHONPATH", "")])
    with T.Participant(dds_domain, "parent", namespace=topic_prefix) as node:
        sub = node.create_subscription("cmd", M.ExciterCommand)
        ack = node.create_publisher("ack", M.LinkStats)
        child = subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(dds_domain), topic_prefix],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            got: list = []
            assert _until(lambda: got.extend(sub.take()) or len(got) >= 5, 20.0), got
            assert [m.values for m in got] == [[-0.5 * i] for i in range(5)]
            assert [m.seq for m in got] == list(range(5))
            nodes = node.discovered_nodes(5.0, expect=[f"{topic_prefix}/child_controller"])
            assert f"{topic_prefix}/child_controller" in [n.fully_qualified_name for n in nodes]
            child_node = next(n for n in nodes if n.name == "child_controller")
            assert len(child_node.writer_gids) == 1 and len(child_node.reader_gids) == 1
            assert ack.wait_for_subscribers(1, 10.0)
            ack.publish(M.LinkStats(link="parent->child"))
            out, err = child.communicate(timeout=15)
            assert child.returncode == 0, err
            assert "ack parent->child" in out
        finally:
            if child.poll() is None:
                child.kill()
                child.wait(5)
