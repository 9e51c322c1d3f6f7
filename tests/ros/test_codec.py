"""The generated CDR codec (``_msgs.encoder`` / ``_msgs.decoder``) against cyclonedds and rosbags.

Every type of the type store (the Jazzy standard interfaces and ``wadc_interfaces``) is filled
with random values, many times over; the generated serializer must give the bytes of cyclonedds
and rosbags, and the generated deserializer the message cyclonedds gives (same value types).
"""

from __future__ import annotations

import random
import re

import pytest
from rosbags.interfaces import Nodetype

from wadc_ros import _msgs as M

_RANGES = {
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "byte": (0, 2**7 - 1),  # octet; rosbags packs it as int8, so both agree below 128
    "char": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
}


def _value(rng: random.Random, spec: tuple[str, int]):
    base, bound = spec
    if base == "string":
        n = rng.randint(0, bound or 9)
        return "".join(rng.choice("abcZ_ü€ 0") for _ in range(n))
    if base == "bool":
        return rng.random() < 0.5
    if base == "float32":
        return rng.choice([0.0, 1.5, -2.25, 3.0e38, -0.0])
    if base == "float64":
        return rng.choice([0.0, 1.0 / 3.0, -2.5e-300, 1.7e308, rng.uniform(-9, 9)])
    lo, hi = _RANGES[base]
    return rng.choice([lo, hi, 0, rng.randint(lo, hi)])


def _random_message(rng: random.Random, name: str):
    kwargs = {}
    for fname, (kind, arg) in M._fielddefs(name):
        if kind == Nodetype.BASE:
            kwargs[fname] = _value(rng, arg)
        elif kind == Nodetype.NAME:
            kwargs[fname] = _random_message(rng, arg)
        else:
            (skind, sarg), count = arg
            if kind == Nodetype.ARRAY:
                n = count
            else:
                n = min(rng.choice([0, 1, 2, rng.randint(0, 6)]), count or 6)
            kwargs[fname] = [
                _random_message(rng, sarg) if skind == Nodetype.NAME else _value(rng, sarg)
                for _ in range(n)
            ]
    return M.get_type(name)(**kwargs)


ALL_TYPES = sorted(M.TYPESTORE.fielddefs)


@pytest.mark.parametrize("name", ALL_TYPES)
def test_generated_codec_equals_cyclonedds_and_rosbags(name):
    rng = random.Random(name)
    enc, dec = M.encoder(name), M.decoder(name)
    for _ in range(12):
        msg = _random_message(rng, name)
        ref = M.to_cdr(msg)
        assert enc(msg) == ref
        assert bytes(M.TYPESTORE.serialize_cdr(M.to_rosbags(msg), name)) == ref
        got, want = dec(ref), M.from_cdr(name, ref)
        assert got == want
        assert repr(got) == repr(want)  # same value types (bytes for uint8[N], lists, ...)
        assert dec(ref + b"\0" * (-len(ref) % 4)) == want  # wire padding ignored
        assert dec(memoryview(ref)) == want


def test_generated_codec_rejects_bad_input():
    dec = M.decoder(M.PdcFrame)
    data = M.encoder(M.PdcFrame)(M.PdcFrame(frames=[M.PhasorFrame(line_names=["16_17"])]))
    for bad in (data[:-9], data[:7], b"\x00\x07\x00\x00" + data[4:]):
        with pytest.raises(ValueError):
            dec(bad)
    with pytest.raises(ValueError):  # fixed-size array of the wrong length
        M.encoder(M.Gid)(M.Gid(data=[1, 2, 3]))
    with pytest.raises(ValueError):  # value out of range for its field
        M.encoder(M.PhasorFrame)(M.PhasorFrame(pmu_id=70000))


def test_big_endian_falls_back_to_cyclonedds():
    from cyclonedds.idl._support import Endianness

    msg = M.ExciterCommand(generators=["G3"], values=[0.5], seq=3, source="C1")
    be = msg.serialize(use_version_2=False, endianness=Endianness.Big)
    assert be[:2] == b"\x00\x00"
    assert M.decoder(M.ExciterCommand)(be) == msg


def test_generated_source_is_derived_and_readable():
    src = M.codec_source(M.PhasorFrame, "enc")
    # the layout comes from the .msg file: every field is read from the message
    fields = [f for f, _ in M.TYPESTORE.fielddefs["wadc_interfaces/msg/PhasorFrame"][1]]
    assert all(re.search(rf"\.{f}\b", src) for f in fields)
    assert "def _dec_wadc_interfaces_msg_PdcFrame" in M.codec_source(M.PdcFrame, "dec")


def test_bounds_are_checked_like_cyclonedds():
    desc = M.get_type("rcl_interfaces/msg/ParameterDescriptor")
    rng = M.get_type("rcl_interfaces/msg/IntegerRange")
    msg = desc(integer_range=[rng(), rng()])  # integer_range is IntegerRange[<=1]
    with pytest.raises(Exception, match="integer_range"):
        M.to_cdr(msg)
    with pytest.raises(ValueError):
        M.encoder(desc)(msg)


# --------------------------------------------------------------------------------------------
# MCAP Message records written in batches (the recorder's fast path)
# --------------------------------------------------------------------------------------------
def test_recorder_batches_write_the_same_file_as_mcap_writer(tmp_path, monkeypatch):
    from wadc_ros import _recorder as R

    rng = random.Random(5)
    frames = [M.to_cdr(_random_message(rng, "wadc_interfaces/msg/PhasorFrame")) for _ in range(40)]
    cmds = [M.to_cdr(_random_message(rng, "wadc_interfaces/msg/ExciterCommand")) for _ in range(9)]
    monkeypatch.setattr(R, "software_versions", lambda: {"wadc": "test"})

    def record(path, fast: bool) -> bytes:
        rec = R.McapRecorder(path, {"scenario": {"name": "x"}}, chunk_size=4096)
        rec._fast = fast and rec._fast
        t = 1_700_000_000_000_000_000
        for k in range(0, 40, 7):
            rec.write_batch(
                "/wadc/pmu/pmu1",
                "wadc_interfaces/PhasorFrame",
                [(d, t + i) for i, d in enumerate(frames[k : k + 7])],
                t + k,
            )
            rec.write_batch(
                "/wadc/controller/command",
                "wadc_interfaces/msg/ExciterCommand",
                [(d, t - 1) for d in cmds[k // 7 : k // 7 + 2]],
                t + k + 1,
            )
        rec.close()
        return path.read_bytes()

    probe = R.McapRecorder(tmp_path / "probe.mcap")
    assert probe._fast, "the fast path is not available with this mcap version"
    probe.close()
    fast = record(tmp_path / "fast.mcap", True)
    slow = record(tmp_path / "slow.mcap", False)
    assert fast == slow
    rec = R.read_recording(tmp_path / "fast.mcap")
    assert [m.data for m in rec.on_topic("/wadc/pmu/pmu1")] == frames
    assert rec.statistics.message_count == len(rec.messages)
