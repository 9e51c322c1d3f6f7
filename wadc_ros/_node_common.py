"""Helpers shared by the node entry points: ROS-style parameters, topics, stop handling.

Parameters are declared with defaults (as ``declare_parameter`` does in rclpy) and overridden
from the command line the way ``ros2 run`` passes them: ``--ros-args -p name:=value`` (values
parsed as YAML) and ``--params-file FILE.yaml`` (``/**:`` or ``<node name>:`` sections with
``ros__parameters``).
"""

from __future__ import annotations

import gc
import json
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from ._transport import QosProfile

__all__ = [
    "NAMESPACE",
    "TOPICS",
    "GRAPH_QOS",
    "HopTimes",
    "StopFlag",
    "freeze_gc",
    "node_security",
    "parse_parameters",
    "pmu_topic",
    "set_realtime_priority",
    "valid_rt_priority",
    "wait_matched",
    "write_result",
]

NAMESPACE = "/wadc"
"""Namespace of the wadc nodes; topics are relative to it unless absolute."""

TOPICS = {
    "clock": "/clock",
    "raw": "grid/raw_phasors",
    "modulation": "grid/modulation",
    "aligned": "pdc/aligned",
    "command": "controller/command",
    "status": "controller/status",
    "link_stats": "links/stats",
}
"""Topic names (relative ones resolve to ``/wadc/...``); per-PMU frames: :func:`pmu_topic`."""

GRAPH_QOS = QosProfile(depth=1000, reliable=True)
"""QoS of the graph's internal streams (raw phasors, aligned sets, commands): RELIABLE,
KEEP_LAST 1000, so lockstep runs lose nothing while a consumer is busy."""


def pmu_topic(pmu_id: int) -> str:
    """Topic of one PMU's frames (``pmu/pmu<ID>``, i.e. ``/wadc/pmu/pmu<ID>``)."""
    return f"pmu/pmu{int(pmu_id)}"


def _yaml_value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def parse_parameters(
    node_name: str, defaults: dict[str, Any], argv: Sequence[str] | None = None
) -> dict[str, Any]:
    """Return the node's parameters: the declared defaults overridden from the command line.

    Parameters
    ----------
    node_name : str
        Node name (selects the ``<node_name>:`` section of a parameter file).
    defaults : dict
        Declared parameters and their defaults; the type of an override must match.
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    dict
        Parameter values.

    Raises
    ------
    SystemExit
        On an undeclared parameter or a value of the wrong type.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if "-h" in args or "--help" in args:
        print(f"usage: {node_name} [--ros-args] [-p NAME:=VALUE ...] [--params-file FILE]")
        print("parameters (defaults):")
        for name, value in defaults.items():
            print(f"  {name} := {value!r}")
        raise SystemExit(0)
    params = dict(defaults)
    overrides: dict[str, Any] = {}
    i = 0
    while i < len(args):
        a = args[i]
        if a in ("-p", "--param") and i + 1 < len(args):
            name, sep, value = args[i + 1].partition(":=")
            if not sep:
                raise SystemExit(f"{node_name}: parameter {args[i + 1]!r} is not name:=value")
            overrides[name] = _yaml_value(value)
            i += 2
        elif a == "--params-file" and i + 1 < len(args):
            doc = yaml.safe_load(Path(args[i + 1]).read_text(encoding="utf-8")) or {}
            for key in ("/**", node_name, f"{NAMESPACE}/{node_name}"):
                section = doc.get(key, {}) or {}
                overrides.update(section.get("ros__parameters", {}) or {})
            i += 2
        else:
            i += 1  # --ros-args, -r remappings and other ROS flags are accepted and ignored
    for name, value in overrides.items():
        if name not in defaults:
            raise SystemExit(f"{node_name}: undeclared parameter {name!r}")
        want = type(defaults[name])
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if want is str and value is None:
            value = ""
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise SystemExit(
                f"{node_name}: parameter {name!r} must be {want.__name__}, got {value!r}"
            )
        params[name] = value
    if "scenario" in params and not params["scenario"]:
        raise SystemExit(f"{node_name}: parameter 'scenario' is required (-p scenario:=FILE.toml)")
    return params


class StopFlag:
    """Set by SIGTERM / SIGINT, so that a node finishes its loop and writes its result."""

    def __init__(self) -> None:
        self.stop = False
        signal.signal(signal.SIGTERM, self._handler)
        signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum: int, frame: Any) -> None:
        self.stop = True

    def __bool__(self) -> bool:
        return self.stop


def wait_matched(
    endpoints: Sequence[tuple[Any, int]], stop: StopFlag | None, timeout_s: float
) -> bool:
    """Wait until every ``(publisher or subscription, count)`` has ``count`` matched peers.

    Returns
    -------
    bool
        True if all matched before ``timeout_s`` (s) or a stop request.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not (stop and stop.stop):
        ok = True
        for ep, n in endpoints:
            have = (
                ep.subscription_count if hasattr(ep, "subscription_count") else ep.publisher_count
            )
            if have < n:
                ok = False
                break
        if ok:
            return True
        time.sleep(0.005)
    return False


def freeze_gc() -> None:
    """Collect once and move every object alive now out of the garbage collector's reach.

    Called by the nodes after their set-up, before the loop: a node process holds about 120 000
    long-lived objects (numpy, scipy, numba, the model), and a full collection over them takes
    about 30 ms, long enough to miss several reporting periods. Frozen objects are never
    scanned again, so the collections during the run only look at the loop's own garbage.
    """
    gc.collect()
    gc.freeze()


def valid_rt_priority(priority: Any) -> bool:
    """Whether ``priority`` is an ``rt_priority``: an int 0-99 (0 = normal scheduling)."""
    return not isinstance(priority, bool) and isinstance(priority, int) and 0 <= priority <= 99


def set_realtime_priority(node: str, priority: int) -> str:
    """Run this process's threads under ``SCHED_FIFO`` at ``priority`` (1-99); 0 leaves it.

    Called before the DDS participant is created, so that the Cyclone DDS threads (receive,
    timed events) inherit the policy: on a loaded machine a woken node then preempts the
    ordinary processes instead of waiting for its time slice, which is what keeps the
    measurement-to-command latency's tail short (``bench/graph_latency.py --load``). Needs
    CAP_SYS_NICE or an ``rtprio`` resource limit; without it the node says so on stderr and
    runs on under normal scheduling. The kernel's real-time throttling
    (``/proc/sys/kernel/sched_rt_runtime_us``) still bounds what a runaway node could take.

    Returns
    -------
    str
        The policy in force, for the node's result: ``"SCHED_OTHER"``, ``"SCHED_FIFO 50"`` or
        ``"SCHED_OTHER (SCHED_FIFO 50 refused: ...)"``.

    Raises
    ------
    SystemExit
        If ``priority`` is not an integer in 0-99.
    """
    if not valid_rt_priority(priority):
        raise SystemExit(f"{node}: parameter 'rt_priority' must be an int 0-99, got {priority!r}")
    if priority == 0:
        return "SCHED_OTHER"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        why = getattr(exc, "strerror", None) or str(exc)
        log(node, f"WARNING: rt_priority {priority} not applied ({why}): normal scheduling")
        return f"SCHED_OTHER (SCHED_FIFO {priority} refused: {why})"
    return f"SCHED_FIFO {priority}"


class HopTimes:
    """Wall-clock timing of a node's part of the critical path, for the latency breakdown.

    Per input message: ``hop_in`` = its arrival (after the take and decode) minus the writer's
    DDS source time stamp (both from this host's clock), ``work`` = from that arrival to the
    publication of what the node made of it. ``bench/graph_latency.py`` prints them per hop.
    The pmu node and the controller time their work only when their input link
    (``pmu_to_pdc``, ``pdc_to_controller``) has no emulated delay: otherwise the output leaves
    later, by the delay, and the hops alone are recorded.

    Parameters
    ----------
    keep : int
        Number of most recent messages kept.
    """

    def __init__(self, keep: int = 5000) -> None:
        self.hop_in: deque[float] = deque(maxlen=keep)
        self.work: deque[float] = deque(maxlen=keep)

    def add(self, source_ns: int, arrival_ns: int, done_ns: int | None = None) -> None:
        """Record one message (ns since the epoch); ``done_ns`` None (or 0): no output timed."""
        self.hop_in.append((arrival_ns - source_ns) * 1e-9)
        if done_ns:
            self.work.append((done_ns - arrival_ns) * 1e-9)

    def result(self) -> dict[str, list[float]]:
        """``{"wall_hop_in_s": [...], "wall_work_s": [...]}`` (s)."""
        return {"wall_hop_in_s": list(self.hop_in), "wall_work_s": list(self.work)}


def write_result(path: str, data: dict[str, Any]) -> None:
    """Write a node's result JSON atomically (nothing if ``path`` is empty)."""
    if not path:
        return
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(data, fh, default=float)
    os.replace(tmp, path)


def log(node: str, text: str) -> None:
    """Print one log line on stderr (the orchestrator keeps it in the node's log file)."""
    print(f"[{node}] {text}", file=sys.stderr, flush=True)


def or_exit(node_name: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Call a loader; bad input ends the node with the loader's message and exit status 1."""
    try:
        return fn(*args, **kwargs)
    except (ValueError, OSError) as exc:
        raise SystemExit(f"{node_name}: error: {exc}") from None


def node_security(node: str, keystore: str) -> Any:
    """The DDS Security settings of a node: enclave ``/wadc/<node>`` of ``keystore``, or None.

    Needs the secured stack (``.venv-secure``) when ``keystore`` is not empty.
    """
    if not keystore:
        return None
    from ._security import SecurityConfig

    return SecurityConfig(keystore, f"{NAMESPACE}/{node}")
