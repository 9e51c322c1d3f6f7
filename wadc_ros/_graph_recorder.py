"""Recording a run of the node graph: every topic's raw CDR samples to one MCAP file.

:class:`GraphRecorder` subscribes to the topics :func:`graph_topics` lists and drains them in a
thread; the orchestrator runs one in its own process for plain runs, and ``recorder_node`` runs
one as a process of its own (with the ``/wadc/recorder`` enclave in a secured run).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from . import _msgs as M
from ._node_common import NAMESPACE, TOPICS, pmu_topic
from ._recorder import McapRecorder
from ._scenario import Scenario
from ._transport import Participant, QosProfile, resolve_topic_name

__all__ = ["GraphRecorder", "graph_topics"]


def graph_topics(
    scenario: Scenario, controller: bool = True, pmu_reliable: bool = False
) -> list[tuple[str, Any, QosProfile]]:
    """Fully qualified topics of a run with their types and the recorder's QoS."""
    deep = QosProfile(depth=5000, reliable=True)
    best = QosProfile(depth=5000, reliable=False)
    pmu_q = deep if pmu_reliable else best
    ns = NAMESPACE
    out = [
        (TOPICS["clock"], M.Clock, best),
        (resolve_topic_name(TOPICS["raw"], ns), M.PdcFrame, deep),
        (resolve_topic_name(TOPICS["modulation"], ns), M.ExciterCommand, deep),
        (resolve_topic_name(TOPICS["aligned"], ns), M.PdcFrame, deep),
    ]
    out += [(resolve_topic_name(pmu_topic(i), ns), M.PhasorFrame, pmu_q) for i in scenario.pmu_ids]
    if controller:
        out += [
            (resolve_topic_name(TOPICS["command"], ns), M.ExciterCommand, deep),
            (resolve_topic_name(TOPICS["status"], ns), M.ControllerStatus, deep),
        ]
    return out


class GraphRecorder:
    """Subscribes to every topic of the run and writes the raw samples to MCAP (a thread).

    The samples are recorded as the CDR bytes received (never decoded). The thread drains all
    readers every ``batch_s`` (s) and writes each topic's samples as one batch, so a busy
    graph costs one wake-up per batch rather than one per message; the readers' history
    (KEEP_LAST 5000) holds far more than a batch. Log time = time of the drain.
    """

    def __init__(
        self,
        node: Participant,
        topics: list,
        path: Path,
        meta: dict,
        att: dict,
        batch_s: float = 0.002,
    ) -> None:
        self.rec = McapRecorder(path, meta, att)
        self.subs = [node.create_subscription(t, typ, q) for t, typ, q in topics]
        self.batch_s = batch_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _drain(self) -> int:
        n = 0
        now = time.time_ns()
        for sub in self.subs:
            items = sub.take_raw_data(4096)
            if items:
                self.rec.write_batch(sub.topic, sub.type_name, items, now)
                n += len(items)
        return n

    def _run(self) -> None:
        while not self._stop.wait(self.batch_s):
            self._drain()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self._drain()
        self.rec.close()
