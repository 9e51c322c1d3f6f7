"""ROS 2 node graph of the WADC toolchain over Cyclone DDS (no rclpy needed).

Pure cores (no network): :class:`Link` / :class:`LinkConfig` (channel emulation), :class:`Pmu` /
:class:`Pdc` (synchrophasors and alignment), :class:`DiscreteController` (the controller), the
node cores :class:`GridSimCore`, :class:`PmuPdcCore`, :class:`WadcCore` and the scenario loader
:func:`load_scenario`. Transport: :class:`Participant`, :class:`Publisher`,
:class:`Subscription` and the QoS profiles. Recording: :class:`McapRecorder`,
:func:`read_recording`. Running: :func:`run_scenario`, :func:`run_in_process`, :func:`replay`.

Naming rule for the two kinds of objects that share a name: the plain Python dataclasses of the
cores keep the short name (:class:`PhasorFrame` is the PMU core's frame, :class:`LinkStats` the
link counters); the ROS message types carry a ``Msg`` suffix (:class:`PhasorFrameMsg`,
:class:`LinkStatsMsg`, ...). All message types are also in :mod:`wadc_ros.msgs` under their ROS
names (attribute ``wadc_ros.msgs``: ``wadc_ros.msgs.PhasorFrame``).
"""

from . import _msgs as msgs
from ._channel import Link, LinkConfig, LinkStats
from ._controller import (
    ControllerFileError,
    ControllerModel,
    DiscreteController,
    LatencyRecorder,
    load_controller_file,
)
from ._grid_sim import GridSimCore
from ._msgs import Clock as ClockMsg
from ._msgs import ControllerStatus as ControllerStatusMsg
from ._msgs import ExciterCommand as ExciterCommandMsg
from ._msgs import Header as HeaderMsg
from ._msgs import LinkStats as LinkStatsMsg
from ._msgs import PdcFrame as PdcFrameMsg
from ._msgs import PhasorFrame as PhasorFrameMsg
from ._msgs import Time as TimeMsg
from ._msgs import from_cdr, to_cdr
from ._orchestrate import RunResult, run_in_process, run_scenario
from ._pmu import AlignedSet, Pdc, PdcLimits, PhasorFrame, Pmu, PmuConfig
from ._pmu_pdc_node import PmuPdcCore
from ._recorder import McapRecorder, read_recording
from ._replay import replay
from ._scenario import Scenario, ScenarioError, load_scenario, scenario_from_dict
from ._summary import oscillation_metrics
from ._transport import (
    CLOCK,
    DISCOVERY_INFO,
    LOOPBACK_CONFIG,
    RELIABLE_DEFAULT,
    SENSOR_DATA,
    Participant,
    Publisher,
    QosProfile,
    Subscription,
)
from ._wadc_node import WadcCore

__all__ = [
    "CLOCK",
    "DISCOVERY_INFO",
    "LOOPBACK_CONFIG",
    "RELIABLE_DEFAULT",
    "SENSOR_DATA",
    "AlignedSet",
    "ClockMsg",
    "ControllerFileError",
    "ControllerModel",
    "ControllerStatusMsg",
    "DiscreteController",
    "ExciterCommandMsg",
    "GridSimCore",
    "HeaderMsg",
    "LatencyRecorder",
    "Link",
    "LinkConfig",
    "LinkStats",
    "LinkStatsMsg",
    "McapRecorder",
    "Participant",
    "Pdc",
    "PdcFrameMsg",
    "PdcLimits",
    "PhasorFrame",
    "PhasorFrameMsg",
    "Pmu",
    "PmuConfig",
    "PmuPdcCore",
    "Publisher",
    "QosProfile",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "Subscription",
    "TimeMsg",
    "WadcCore",
    "from_cdr",
    "load_controller_file",
    "load_scenario",
    "msgs",
    "oscillation_metrics",
    "read_recording",
    "replay",
    "run_in_process",
    "run_scenario",
    "scenario_from_dict",
    "to_cdr",
]
