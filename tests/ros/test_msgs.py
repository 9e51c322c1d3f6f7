"""Message types derived from wadc_interfaces/msg: CDR against two independent encoders."""

from __future__ import annotations

import re
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from rosbags.typesys import get_types_from_msg

from wadc_ros import _msgs as M

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / "wadc_interfaces"


def _time(sec: int, nanosec: int):
    return M.Time(sec=sec, nanosec=nanosec)


def _phasor(pmu_id: int = 3, n_lines: int = 4) -> M.PhasorFrame:
    return M.PhasorFrame(
        header=M.Header(stamp=_time(-12, 999_999_999), frame_id=f"PMU-{pmu_id} bus 16 ü"),
        pmu_id=pmu_id,
        bus=16,
        voltage_magnitude=1.0312,
        voltage_angle=-0.7354,
        frequency=59.987,
        rocof=-0.0421,
        line_names=[f"16_{17 + i}" for i in range(n_lines)],
        current_magnitude=[0.5 + 0.25 * i for i in range(n_lines)],
        current_angle=[-0.3 * i - 0.1 for i in range(n_lines)],
        active_power=[-2.24 + i for i in range(n_lines)],
        reactive_power=[0.1 * (-1) ** i for i in range(n_lines)],
        seq=4_000_000_000,
        stat=M.PhasorFrame.STAT_PMU_SYNC_ERROR | M.PhasorFrame.STAT_DATA_MODIFIED | (3 << 6),
        quality=M.PhasorFrame.QUALITY_STALE | M.PhasorFrame.QUALITY_NOISY,
    )


def _samples() -> dict[str, object]:
    hdr = M.Header(stamp=_time(1_700_000_000, 20_000_000), frame_id="pdc")
    return {
        "wadc_interfaces/msg/PhasorFrame": _phasor(),
        "wadc_interfaces/msg/PdcFrame": M.PdcFrame(
            header=hdr,
            seq=77,
            frames=[_phasor(1, 3), _phasor(2, 0), _phasor(5, 7)],
            expected_count=4,
            missing_count=1,
            missing_pmu_ids=[4],
            late_count=2,
            wait_time=0.0125,
        ),
        "wadc_interfaces/msg/ExciterCommand": M.ExciterCommand(
            header=hdr,
            generators=["G3", "G10", "G7"],
            values=[-0.1, 0.0371, -1e-9],
            seq=12,
            source="C1 (mixed H2/Hinf)",
        ),
        "wadc_interfaces/msg/LinkStats": M.LinkStats(
            header=hdr,
            link="pmu3->pdc",
            sent=2**40 + 1,
            delivered=2**40 - 17,
            dropped=18,
            late=3,
            out_of_order=1,
            latency_mean=0.0412,
            latency_max=0.25,
            latency_p95=0.081,
            seq=9,
        ),
        "wadc_interfaces/msg/ControllerStatus": M.ControllerStatus(
            header=hdr,
            controller="C1",
            state=M.ControllerStatus.STATE_HOLD,
            seq=5,
            input_seq=4,
            input_age=-0.001,
            missing_inputs=["P_16_17", "dVa_16_17"],
            saturated_count=2,
            compute_time=3.2e-5,
            message="input P_16_17 missing; output held",
        ),
    }


def test_package_files_list_every_msg():
    msgs = sorted(p.name for p in (PKG / "msg").glob("*.msg"))
    assert {"PhasorFrame.msg", "PdcFrame.msg", "ExciterCommand.msg"} <= set(msgs)
    cmake = (PKG / "CMakeLists.txt").read_text()
    assert "rosidl_generate_interfaces" in cmake
    assert sorted(re.findall(r'"msg/(\w+\.msg)"', cmake)) == msgs
    assert "DEPENDENCIES builtin_interfaces std_msgs" in cmake
    root = ET.parse(PKG / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "wadc_interfaces"
    assert {e.text for e in root.iter("depend")} == {"builtin_interfaces", "std_msgs"}
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    assert {e.text for e in root.iter("buildtool_depend")} == {
        "ament_cmake",
        "rosidl_default_generators",
    }


def test_types_are_derived_from_the_msg_files():
    assert set(M.CUSTOM_TYPES) == {
        f"wadc_interfaces/msg/{p.stem}" for p in (PKG / "msg").glob("*.msg")
    }
    for name in M.CUSTOM_TYPES:
        cls = M.get_type(name)
        fields = [f.name for f in cls.__dataclass_fields__.values()]
        parsed = get_types_from_msg(
            (PKG / "msg" / f"{name.rsplit('/', 1)[1]}.msg").read_text(), name
        )
        assert fields == [f for f, _ in parsed[name][1]]
        assert cls.__idl_typename__ == M.dds_type_name(name)
        assert cls.__idl_annotations__["extensibility"] == "final"
    assert M.PhasorFrame.__idl_typename__ == "wadc_interfaces::msg::dds_::PhasorFrame_"
    assert M.Header.__idl_typename__ == "std_msgs::msg::dds_::Header_"
    assert M.Time.__idl_typename__ == "builtin_interfaces::msg::dds_::Time_"
    assert M.Clock.__idl_typename__ == "rosgraph_msgs::msg::dds_::Clock_"
    assert (
        M.ParticipantEntitiesInfo.__idl_typename__
        == "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
    )
    # standard types come from the rosbags Jazzy store, not from files of this project
    assert [f for f, _ in M.TYPESTORE.fielddefs["std_msgs/msg/Header"][1]] == ["stamp", "frame_id"]
    assert M.Gid().data == [0] * 16  # Jazzy rmw_dds_common/Gid: char[16] -> uint8[16]


def test_constants_and_defaults():
    p = M.PhasorFrame
    assert p.STAT_DATA_ERROR_MASK == 0xC000
    assert p.STAT_PMU_SYNC_ERROR == 1 << 13
    assert p.STAT_DATA_SORTING_BY_ARRIVAL == 1 << 12
    assert p.STAT_PMU_TRIGGER == 1 << 11
    assert p.STAT_CONFIG_CHANGE == 1 << 10
    assert p.STAT_DATA_MODIFIED == 1 << 9
    assert p.STAT_TIME_QUALITY_MASK == 0b111 << 6
    assert p.STAT_UNLOCKED_TIME_MASK == 0b11 << 4
    single = [
        p.STAT_DATA_ERROR_MASK,
        p.STAT_PMU_SYNC_ERROR,
        p.STAT_DATA_SORTING_BY_ARRIVAL,
        p.STAT_PMU_TRIGGER,
        p.STAT_CONFIG_CHANGE,
        p.STAT_DATA_MODIFIED,
        p.STAT_TIME_QUALITY_MASK,
        p.STAT_UNLOCKED_TIME_MASK,
        p.STAT_TRIGGER_REASON_MASK,
    ]
    acc = 0
    for bits in single:
        assert acc & bits == 0
        acc |= bits
    assert acc == 0xFFFF
    f = M.PhasorFrame()
    assert f.line_names == [] and f.seq == 0 and f.header.stamp.sec == 0 and f.quality == 0
    assert M.PhasorFrame().line_names is not M.PhasorFrame().line_names


@pytest.mark.parametrize("type_name", sorted(_samples()))
def test_cdr_matches_rosbags_and_mcap_ros2(type_name):
    msg = _samples()[type_name]
    data = M.to_cdr(msg)
    assert data[:4] == b"\x00\x01\x00\x00"
    # rosbags' generated serializer
    ref = bytes(M.TYPESTORE.serialize_cdr(M.to_rosbags(msg), type_name))
    assert data == ref
    # mcap-ros2-support's encoder, built from the MCAP schema text
    schema = M.msgdef_text(type_name)
    enc = serialize_dynamic(type_name, schema)[type_name]
    assert bytes(enc(msg)) == data
    # the generated codec (what the transport uses) gives the same bytes and message
    assert M.encoder(type_name)(msg) == data
    assert M.decoder(type_name)(data) == msg
    assert M.decoder(type_name)(ref) == M.from_cdr(type_name, ref)
    # round trips
    assert M.from_cdr(type_name, data) == msg
    assert M.from_cdr(type(msg), data + b"\0" * (-len(data) % 4)) == msg
    assert M.from_rosbags(M.TYPESTORE.deserialize_cdr(data, type_name)) == msg
    dec = generate_dynamic(type_name, schema)[type_name](data)
    assert dec.header.frame_id == msg.header.frame_id
    assert dec.header.stamp.sec == msg.header.stamp.sec


def test_schema_text():
    text = M.msgdef_text("wadc_interfaces/msg/PdcFrame")
    own = (PKG / "msg" / "PdcFrame.msg").read_text()
    assert text.startswith(own)
    sections = text.split("=" * 80 + "\n")
    heads = [s.splitlines()[0] for s in sections[1:]]
    assert sorted(heads) == [
        "MSG: builtin_interfaces/Time",
        "MSG: std_msgs/Header",
        "MSG: wadc_interfaces/PhasorFrame",
    ]
    # every section parses back to the definitions in the type store
    for sec in sections[1:]:
        head, body = sec.split("\n", 1)
        pkg, name = head.removeprefix("MSG: ").split("/")
        full = f"{pkg}/msg/{name}"
        parsed = get_types_from_msg(body, full)
        assert parsed[full][1] == M.TYPESTORE.fielddefs[full][1]
    assert "MSG:" not in M.msgdef_text("builtin_interfaces/msg/Time")


def test_type_hash_and_names():
    # known Jazzy value (rosidl, REP-2011)
    expected = "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"
    assert M.type_hash("std_msgs/msg/Header") == expected
    for name in M.CUSTOM_TYPES:
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", M.type_hash(name))
    assert M.normalize_type_name("wadc_interfaces/PhasorFrame") == "wadc_interfaces/msg/PhasorFrame"
    assert M.normalize_type_name("wadc_interfaces::msg::dds_::PhasorFrame_") == (
        "wadc_interfaces/msg/PhasorFrame"
    )
    assert M.ros_type_name(M.PhasorFrame()) == "wadc_interfaces/msg/PhasorFrame"
    assert M.get_type("std_msgs/Header") is M.Header
    with pytest.raises(KeyError):
        M.get_type("wadc_interfaces/msg/Nope")


def test_stamps():
    for t in (0, 1, 1_999_999_999, -1, -1_500_000_000, 1_700_000_000_123_456_789):
        s = M.stamp_from_ns(t)
        assert 0 <= s.nanosec < 1_000_000_000
        assert M.stamp_to_ns(s) == t


def test_serialization_cost():
    frame = _phasor(n_lines=10)
    data = M.to_cdr(frame)
    n = 300
    t0 = time.perf_counter()
    for _ in range(n):
        M.to_cdr(frame)
    t1 = time.perf_counter()
    for _ in range(n):
        M.from_cdr(M.PhasorFrame, data)
    t2 = time.perf_counter()
    enc, dec = M.encoder(M.PhasorFrame), M.decoder(M.PhasorFrame)
    for _ in range(n):
        enc(frame)
    t3 = time.perf_counter()
    for _ in range(n):
        dec(data)
    t4 = time.perf_counter()
    ser_us, de_us = (t1 - t0) / n * 1e6, (t2 - t1) / n * 1e6
    gser_us, gde_us = (t3 - t2) / n * 1e6, (t4 - t3) / n * 1e6
    print(f"PhasorFrame (10 lines, {len(data)} B): serialize {ser_us:.1f} us, {de_us:.1f} us back")
    print(f"generated codec: serialize {gser_us:.1f} us, {gde_us:.1f} us back")
    assert ser_us < 5000 and de_us < 5000  # generous: a loaded CI machine
    assert gser_us < 5000 and gde_us < 5000
