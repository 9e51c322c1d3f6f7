"""``pmu`` node: the scenario's PMUs and PDC (adapter over PmuPdcCore).

Subscribes to ``/wadc/grid/raw_phasors``; publishes every PMU's frames on
``/wadc/pmu/pmu<ID>`` and the aligned sets on ``/wadc/pdc/aligned``, after the emulated
``pmu_to_pdc`` link. In lockstep each raw step ends with a step marker on ``/wadc/pdc/aligned``.
"""

from __future__ import annotations

import time

from . import _msgs as M
from ._node_common import (
    GRAPH_QOS,
    NAMESPACE,
    TOPICS,
    HopTimes,
    StopFlag,
    freeze_gc,
    log,
    node_security,
    or_exit,
    parse_parameters,
    pmu_topic,
    set_realtime_priority,
    wait_matched,
    write_result,
)
from ._pmu_pdc_node import PmuPdcCore, step_marker
from ._scenario import load_scenario
from ._transport import RELIABLE_DEFAULT, SENSOR_DATA, Participant

NODE = "pmu"
PARAMETERS = {
    "scenario": "",  # scenario TOML file
    "domain_id": 0,  # DDS domain (ROS_DOMAIN_ID)
    "clock": "",  # "" = from the scenario, or lockstep / realtime
    "wait_subscribers": 1,  # readers of /wadc/pdc/aligned to wait for before starting
    "expect_recorder": False,  # also wait for one reader on every PMU topic
    "pmu_qos": "sensor_data",  # QoS of the per-PMU topics: sensor_data or reliable
    "start_timeout_s": 60.0,  # wall-clock limit for the start handshake
    "result_file": "",  # JSON with counters, written at the end
    "keystore": "",  # DDS Security keystore: join with enclave /wadc/<node> ("" = plain)
    "rt_priority": 0,  # SCHED_FIFO priority 1-99 of all the node's threads (0 = normal)
}


def main(argv: list[str] | None = None) -> int:
    """Run the node until SIGTERM; return the exit status."""
    p = parse_parameters(NODE, PARAMETERS, argv)
    sc = or_exit(NODE, load_scenario, p["scenario"])
    lockstep = (p["clock"] or sc.clock) == "lockstep"
    core = PmuPdcCore(sc)
    sched = set_realtime_priority(NODE, p["rt_priority"])
    stop = StopFlag()
    qos = RELIABLE_DEFAULT if p["pmu_qos"] == "reliable" else SENSOR_DATA
    node = Participant(
        p["domain_id"], NODE, namespace=NAMESPACE, security=node_security(NODE, p["keystore"])
    )
    try:
        pubs = {i: node.create_publisher(pmu_topic(i), M.PhasorFrame, qos) for i in sc.pmu_ids}
        pub_pdc = node.create_publisher(TOPICS["aligned"], M.PdcFrame, GRAPH_QOS)
        need = [(pub_pdc, p["wait_subscribers"])]
        if p["expect_recorder"]:
            need += [(pub, 1) for pub in pubs.values()]
        if not wait_matched(need, stop, p["start_timeout_s"]):
            log(NODE, "start handshake timed out or stopped")
            return 1
        sub_raw = node.create_subscription(TOPICS["raw"], M.PdcFrame, GRAPH_QOS)
        freeze_gc()
        ref = None  # (simulated time s, wall time s) of the latest raw message (realtime)
        hops = HopTimes()
        instant = sc.links["pmu_to_pdc"].instant
        cpu0, tcpu0 = time.process_time(), time.thread_time()
        while not stop:
            msgs = sub_raw.take()
            t_take = time.time_ns()
            for raw in msgs:
                t_k = M.stamp_to_ns(raw.header.stamp) * 1e-9
                ref = (t_k, time.monotonic())
                frames = core.on_raw(raw)
                now = t_k if lockstep else ref[0] + time.monotonic() - ref[1]
                sets = core.poll(now)
                for s in sets:  # the aligned sets first: they are the critical path
                    pub_pdc.publish(s)
                if lockstep:
                    pub_pdc.publish(step_marker(t_k, int(raw.seq)))
                else:  # the work is timed when the sets go out on arrival
                    done = time.time_ns() if sets and instant else None
                    hops.add(raw.sample_info.source_timestamp, t_take, done)
                for f in frames:
                    pubs[f.pmu_id].publish(f)
            if not lockstep and ref is not None:
                now = ref[0] + time.monotonic() - ref[1]
                for s in core.poll(now):
                    pub_pdc.publish(s)
                nxt = core.next_release_s()
                timeout = 0.01 if nxt is None else min(0.01, max(0.0, nxt - now))
            else:
                timeout = 0.05
            if not msgs:
                sub_raw.wait(timeout)
        res = core.result()
        res["loop_cpu_s"] = time.process_time() - cpu0
        res["loop_thread_cpu_s"] = time.thread_time() - tcpu0
        res["clock"] = "lockstep" if lockstep else "realtime"
        res["scheduling"] = sched
        res.update(hops.result())
        write_result(p["result_file"], res)
        return 0
    finally:
        node.close()


if __name__ == "__main__":
    raise SystemExit(main())
