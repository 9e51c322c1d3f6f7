"""``wadc replay``: publish a recording onto its topics at its original timing or faster.

Messages are published as the recorded CDR bytes (no decoding) on publishers with the graph's
QoS. Timing: ``log`` follows the MCAP log times; ``sim`` follows the simulated time of the
latest ``/clock`` message *published* before each message (the original timing of a lockstep
run, which was recorded faster than real time); ``auto`` picks ``sim`` when the recording's
metadata says the run was lockstep. ``rate`` divides every interval.

The recorder drains its readers in batches that share one log time, so in log order a batch's
``/clock`` samples come before all its other messages; ordering by the writers' publication
time stamps (MCAP ``publish_time``, the DDS source time stamps, all from this host's clock)
keeps each message with the step that produced it instead of bunching a batch on its last
clock tick.
"""

from __future__ import annotations

import os
import time
from typing import Any

from . import _msgs as M
from ._node_common import GRAPH_QOS
from ._recorder import read_recording
from ._transport import CLOCK, SENSOR_DATA, Participant

__all__ = ["replay", "schedule"]


def schedule(rec: Any, timing: str = "auto") -> list[tuple[float, Any]]:
    """Return ``(offset_s, message)`` pairs of a recording in publication order.

    Parameters
    ----------
    rec : Recording
        From :func:`~wadc_ros._recorder.read_recording`.
    timing : {"auto", "log", "sim"}
        Time base (see the module docstring).

    Returns
    -------
    list of tuple
        Offsets (s) from the first message, non-decreasing.
    """
    if timing == "auto":
        clock = rec.metadata.get("scenario", {}).get("clock", "")
        timing = "sim" if clock == "lockstep" and "/clock" in rec.channels else "log"
    out: list[tuple[float, Any]] = []
    if not rec.messages:
        return out
    if timing == "log":
        t0 = rec.messages[0].log_time_ns
        return [((m.log_time_ns - t0) * 1e-9, m) for m in rec.messages]
    sim = 0.0
    by_publication = sorted(rec.messages, key=lambda m: m.publish_time_ns or m.log_time_ns)
    for m in by_publication:
        if m.topic == "/clock":
            sim = max(sim, M.stamp_to_ns(m.decode().clock) * 1e-9)
        out.append((sim, m))
    return out


def replay(
    path: str | os.PathLike[str],
    rate: float = 1.0,
    domain_id: int = 0,
    topics: list[str] | None = None,
    timing: str = "auto",
    wait_subscribers_s: float = 0.0,
) -> dict[str, Any]:
    """Publish a recording on a (loopback-only by default) DDS domain.

    Parameters
    ----------
    path : path-like
        MCAP recording.
    rate : float
        Speed factor (> 0).
    domain_id : int
        DDS domain.
    topics : list of str, optional
        Only these topics.
    timing : {"auto", "log", "sim"}
        Time base.
    wait_subscribers_s : float
        Wait up to this long (s) for at least one subscriber on each topic first.

    Returns
    -------
    dict
        ``messages``, ``topics`` and ``wall_s``.
    """
    if not rate > 0:
        raise ValueError(f"replay: rate must be > 0, got {rate}")
    rec = read_recording(path)
    items = [(t, m) for t, m in schedule(rec, timing) if topics is None or m.topic in topics]
    node = Participant(domain_id, "replay", namespace="/wadc")
    try:
        pubs = {}
        for topic, typ in rec.channels.items():
            if topics is not None and topic not in topics:
                continue
            qos = CLOCK if topic == "/clock" else SENSOR_DATA if "/pmu/" in topic else GRAPH_QOS
            pubs[topic] = node.create_publisher(topic, M.get_type(typ), qos)
        if wait_subscribers_s > 0:
            deadline = time.monotonic() + wait_subscribers_s
            while time.monotonic() < deadline and not all(
                p.subscription_count for p in pubs.values()
            ):
                time.sleep(0.01)
        w0 = time.monotonic()
        for t, m in items:
            delay = w0 + t / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pubs[m.topic].publish_raw(m.data)
        time.sleep(0.2)  # let reliable samples drain before the writers go
        return {"messages": len(items), "topics": len(pubs), "wall_s": time.monotonic() - w0}
    finally:
        node.close()
