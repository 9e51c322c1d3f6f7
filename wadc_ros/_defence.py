"""Application-level defences of the node graph, with or without DDS Security.

DDS Security (:mod:`wadc_ros._security`) authenticates participants and encrypts the wire, but
it cannot tell a fresh command from a recorded one that an insider replays, nor a plausible
phasor from a falsified one sent with valid credentials. The guards here check the content:

* :class:`CommandGuard`, on the exciter side, for ``ExciterCommand`` messages: an allow-list of
  sources, a flood limit (commands per second per source), freshness (the stamp within a window
  of the receiver's clock), strictly increasing sequence numbers per source, finite values,
  bounds and a rate-of-change limit on the modulation of each generator.
* :class:`FrameGuard`, on the PDC/controller side, for PMU frames (the wire ``PhasorFrame``
  message or the core :class:`wadc_ros._pmu.PhasorFrame`): known PMU ids, a flood limit,
  freshness, increasing sequence numbers, finite values, frequency, ROCOF and voltage magnitude
  ranges, and the voltage angle jump between consecutive frames of one PMU (false data).

Every rejection is counted by reason code in a :class:`RejectionLog` and logged on the
``wadc_ros.defence`` logger (the first ``log_first`` of each source and reason at WARNING, the
rest at DEBUG, so that a flood does not flood the log too). Times are in seconds on the
receiver's clock (simulated time in lockstep runs, wall-clock time otherwise); modulation in pu.

Configuration is TOML-ready: ``CommandGuardConfig.from_dict(table)`` and
``FrameGuardConfig.from_dict(table)``; errors name the field and the value. The fields are
documented on the config classes and in ``docs/security.md``.
"""

from __future__ import annotations

import cmath
import logging
import math
from collections import Counter, deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any

__all__ = [
    "CommandGuard",
    "CommandGuardConfig",
    "FrameGuard",
    "FrameGuardConfig",
    "Reason",
    "Rejection",
    "RejectionLog",
    "Verdict",
]

LOG = logging.getLogger("wadc_ros.defence")
_EPS = 1e-9  # s or pu: time stamps are integer nanoseconds


class Reason(StrEnum):
    """Reason codes of rejected messages."""

    MALFORMED = "malformed"  #: lengths disagree, empty command
    NOT_FINITE = "not_finite"  #: NaN or infinity in a value
    UNKNOWN_SOURCE = "unknown_source"  #: command source not on the allow-list
    UNKNOWN_GENERATOR = "unknown_generator"  #: command for a generator not on the allow-list
    UNKNOWN_PMU = "unknown_pmu"  #: frame from a PMU id not on the allow-list
    RATE_LIMITED = "rate_limited"  #: more messages per second from one source than allowed
    STALE = "stale"  #: stamp older than the freshness window
    FUTURE = "future"  #: stamp ahead of the receiver's clock by more than the tolerance
    REPLAYED_SEQ = "replayed_seq"  #: sequence number not above the last accepted one
    OUT_OF_BOUNDS = "out_of_bounds"  #: modulation beyond its bound
    RATE_OF_CHANGE = "rate_of_change"  #: modulation changes faster than allowed
    FREQUENCY_RANGE = "frequency_range"  #: frequency outside its plausible range
    ROCOF_RANGE = "rocof_range"  #: |ROCOF| above its plausible bound
    MAGNITUDE_RANGE = "magnitude_range"  #: voltage magnitude outside its plausible range
    ANGLE_JUMP = "angle_jump"  #: voltage angle jumped between consecutive frames


@dataclass(frozen=True)
class Verdict:
    """Result of a guard check.

    Attributes
    ----------
    accepted : bool
        True if the message passed every check.
    reason : Reason or None
        The first failed check.
    detail : str
        Human-readable detail (values and limits).
    """

    accepted: bool
    reason: Reason | None = None
    detail: str = ""

    def __bool__(self) -> bool:
        return self.accepted


_ACCEPT = Verdict(True)


@dataclass(frozen=True)
class Rejection:
    """One rejected message, as kept by :class:`RejectionLog`."""

    time_s: float
    guard: str
    source: str
    reason: Reason
    detail: str


@dataclass
class RejectionLog:
    """Counts and recent records of rejections, shared by any number of guards.

    Attributes
    ----------
    counts : collections.Counter
        ``(guard, reason)`` -> count.
    by_source : collections.Counter
        ``(guard, source, reason)`` -> count.
    recent : collections.deque of Rejection
        The last ``maxlen`` rejections.
    accepted : collections.Counter
        guard -> number of accepted messages.
    log_first : int
        Log this many rejections per (guard, source, reason) at WARNING, the rest at DEBUG.
    """

    counts: Counter[tuple[str, Reason]] = field(default_factory=Counter)
    by_source: Counter[tuple[str, str, Reason]] = field(default_factory=Counter)
    recent: deque[Rejection] = field(default_factory=lambda: deque(maxlen=1000))
    accepted: Counter[str] = field(default_factory=Counter)
    log_first: int = 20

    def reject(self, guard: str, source: str, reason: Reason, detail: str, time_s: float) -> None:
        """Count and log one rejection."""
        self.counts[(guard, reason)] += 1
        key = (guard, source, reason)
        self.by_source[key] += 1
        self.recent.append(Rejection(time_s, guard, source, reason, detail))
        n = self.by_source[key]
        level = logging.WARNING if n <= self.log_first else logging.DEBUG
        suffix = " (further ones at DEBUG)" if n == self.log_first else ""
        LOG.log(level, "%s rejected from %s: %s: %s%s", guard, source, reason, detail, suffix)

    def total(self, guard: str | None = None, reason: Reason | str | None = None) -> int:
        """Number of rejections, optionally of one guard and/or reason."""
        return sum(
            n
            for (g, r), n in self.counts.items()
            if (guard is None or g == guard) and (reason is None or r == reason)
        )

    def as_dict(self) -> dict[str, dict[str, int]]:
        """``{guard: {reason: count}}`` plus ``accepted`` counts (for summaries and JSON)."""
        out: dict[str, dict[str, int]] = {}
        for (g, r), n in sorted(self.counts.items()):
            out.setdefault(g, {})[str(r)] = n
        for g, n in self.accepted.items():
            out.setdefault(g, {})["accepted"] = n
        return out

    def summary(self, enabled: bool, last: int = 20) -> dict[str, Any]:
        """The ``defence`` entry of a node result: counts and the last ``last`` rejections."""
        return {
            "enabled": enabled,
            "rejections": self.as_dict(),
            "recent": [
                {"t_s": r.time_s, "source": r.source, "reason": str(r.reason), "detail": r.detail}
                for r in list(self.recent)[-last:]
            ],
        }


# --------------------------------------------------------------------------------------------
# Configuration helpers
# --------------------------------------------------------------------------------------------
def _from_dict(cls: type, d: Mapping[str, Any], what: str) -> Any:
    if not isinstance(d, Mapping):
        msg = f"{what}: expected a table, got {d!r}"
        raise ValueError(msg)
    names = {f.name: f for f in fields(cls)}
    unknown = sorted(set(d) - set(names))
    if unknown:
        msg = f"{what}: unknown field {unknown[0]!r} (value {d[unknown[0]]!r})"
        raise ValueError(msg)
    kwargs: dict[str, Any] = {}
    for key, value in d.items():
        kind = _FIELD_KINDS[key]
        kwargs[key] = _convert(kind, value, f"{what}: field {key!r}")
    return cls(**kwargs)


def _convert(kind: str, value: Any, where: str) -> Any:
    if kind == "pos" or kind == "pos?" or kind == "nonneg":
        if value is None and kind == "pos?":
            return None
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            msg = f"{where} must be a number, got {value!r}"
            raise ValueError(msg)
        if (kind == "nonneg" and value < 0) or (kind != "nonneg" and not value > 0):
            bound = ">= 0" if kind == "nonneg" else "> 0"
            msg = f"{where} must be {bound}, got {value!r}"
            raise ValueError(msg)
        return float(value)
    if kind == "num":
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            msg = f"{where} must be a number, got {value!r}"
            raise ValueError(msg)
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            msg = f"{where} must be a non-negative integer, got {value!r}"
            raise ValueError(msg)
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            msg = f"{where} must be true or false, got {value!r}"
            raise ValueError(msg)
        return value
    if kind in ("strs?", "ids?"):
        if value is None:
            return None
        item_type = str if kind == "strs?" else int
        if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
            msg = f"{where} must be a list, got {value!r}"
            raise ValueError(msg)
        for item in value:
            if isinstance(item, bool) or not isinstance(item, item_type):
                msg = f"{where} must hold {item_type.__name__} values, got {item!r}"
                raise ValueError(msg)
        return tuple(value)
    raise AssertionError(kind)  # pragma: no cover


_FIELD_KINDS = {
    # CommandGuardConfig
    "allowed_sources": "strs?",
    "allowed_generators": "strs?",
    "freshness_s": "pos",
    "future_tolerance_s": "nonneg",
    "seq_reset_after_s": "pos?",
    "max_abs_pu": "pos",
    "max_rate_pu_per_s": "pos?",
    "max_per_s": "pos?",
    "rate_window_s": "pos",
    # FrameGuardConfig
    "allowed_pmus": "ids?",
    "frequency_min_hz": "num",
    "frequency_max_hz": "num",
    "max_abs_rocof_hz_per_s": "pos?",
    "magnitude_min_pu": "nonneg",
    "magnitude_max_pu": "pos",
    "max_angle_jump_rad": "pos?",
    "stale_s": "pos",
    "require_increasing_seq": "bool",
}


class _RateCounter:
    """Arrivals per source within a sliding window."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self._times: dict[str, deque[float]] = {}

    def arrive(self, source: str, now_s: float) -> int:
        q = self._times.setdefault(source, deque())
        q.append(now_s)
        while q and q[0] <= now_s - self.window_s:
            q.popleft()
        return len(q)


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CommandGuardConfig:
    """Checks on exciter commands (a TOML table ``[defence.commands]``, say).

    Attributes
    ----------
    allowed_sources : tuple of str or None
        ``source`` values accepted (the controller names); None accepts any source.
    allowed_generators : tuple of str or None
        Generators that may be commanded; None accepts any.
    freshness_s : float
        A command whose ``header.stamp`` is older than this on the receiver's clock is stale.
        Set it from the worst legitimate delay (link delay plus jitter plus compute time).
    future_tolerance_s : float
        A stamp ahead of the receiver's clock by more than this is rejected (clock skew).
    seq_reset_after_s : float or None
        After this long without an accepted command from a source, a lower sequence number is
        accepted once (a restarted controller counts from 0 again). Safe together with the
        freshness check: a replayed old command is stale. None: never reset.
    max_abs_pu : float
        Bound on the modulation of each generator (pu).
    max_rate_pu_per_s : float or None
        Bound on the rate of change of each generator's modulation between consecutive
        accepted commands, on their stamps (pu/s). None disables.
    max_per_s : float or None
        Flood limit: commands per ``rate_window_s`` per source, scaled to one second. None
        disables.
    rate_window_s : float
        Window of the flood limit (s).
    """

    allowed_sources: tuple[str, ...] | None = None
    allowed_generators: tuple[str, ...] | None = None
    freshness_s: float = 0.5
    future_tolerance_s: float = 0.05
    seq_reset_after_s: float | None = 2.0
    max_abs_pu: float = 0.1
    max_rate_pu_per_s: float | None = 5.0
    max_per_s: float | None = 200.0
    rate_window_s: float = 1.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CommandGuardConfig:
        """Build from a TOML/JSON table; errors name the field and the value."""
        return _from_dict(cls, d, "defence.commands")


def _stamp_s(stamp: Any) -> float:
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


class CommandGuard:
    """Accept or reject ``ExciterCommand`` messages (see :class:`CommandGuardConfig`).

    Parameters
    ----------
    config : CommandGuardConfig, optional
        The checks.
    log : RejectionLog, optional
        Where rejections are counted (a new one by default).
    name : str
        Guard name in the log.

    Examples
    --------
    >>> guard = CommandGuard(CommandGuardConfig(allowed_sources=("C1",)))
    >>> verdict = guard.check(cmd, now_s=10.02)  # doctest: +SKIP
    >>> if verdict: apply(cmd)  # doctest: +SKIP
    """

    def __init__(
        self,
        config: CommandGuardConfig | None = None,
        log: RejectionLog | None = None,
        name: str = "commands",
    ) -> None:
        self.config = config or CommandGuardConfig()
        self.log = log if log is not None else RejectionLog()
        self.name = name
        self._rate = _RateCounter(self.config.rate_window_s)
        self._last_seq: dict[str, int] = {}
        self._last_accept_s: dict[str, float] = {}
        self._last_value: dict[str, tuple[float, float]] = {}  # generator -> (stamp_s, value)

    def check(self, msg: Any, now_s: float) -> Verdict:
        """Check one command; count and log a rejection.

        Parameters
        ----------
        msg : ExciterCommand
            The command (``header.stamp``, ``generators``, ``values``, ``seq``, ``source``).
        now_s : float
            The receiver's clock (s), on the same time base as the stamps.

        Returns
        -------
        Verdict
            Truthy if accepted. Accepted commands update the sequence and rate-of-change state.
        """
        verdict = self._check(msg, now_s)
        source = str(getattr(msg, "source", ""))
        if verdict.accepted:
            self.log.accepted[self.name] += 1
        else:
            assert verdict.reason is not None
            self.log.reject(self.name, source, verdict.reason, verdict.detail, now_s)
        return verdict

    def _check(self, msg: Any, now_s: float) -> Verdict:
        c = self.config
        source = str(msg.source)
        gens, values = list(msg.generators), [float(v) for v in msg.values]
        if c.allowed_sources is not None and source not in c.allowed_sources:
            return Verdict(False, Reason.UNKNOWN_SOURCE, f"source {source!r} not allowed")
        if c.max_per_s is not None:
            n = self._rate.arrive(source, now_s)
            if n > c.max_per_s * c.rate_window_s:
                return Verdict(False, Reason.RATE_LIMITED, f"{n} commands in {c.rate_window_s:g} s")
        if not gens or len(gens) != len(values):
            return Verdict(False, Reason.MALFORMED, f"{len(gens)} generators, {len(values)} values")
        if not all(math.isfinite(v) for v in values):
            return Verdict(False, Reason.NOT_FINITE, f"values {values}")
        stamp = _stamp_s(msg.header.stamp)
        age = now_s - stamp
        if age > c.freshness_s + _EPS:
            return Verdict(False, Reason.STALE, f"age {age:.3f} s > {c.freshness_s:g} s")
        if -age > c.future_tolerance_s + _EPS:
            return Verdict(False, Reason.FUTURE, f"stamp {-age:.3f} s ahead")
        seq = int(msg.seq)
        last = self._last_seq.get(source)
        if last is not None and seq <= last:
            quiet = now_s - self._last_accept_s.get(source, now_s)
            if c.seq_reset_after_s is None or quiet < c.seq_reset_after_s:
                return Verdict(False, Reason.REPLAYED_SEQ, f"seq {seq} <= last accepted {last}")
        if c.allowed_generators is not None:
            bad = [g for g in gens if g not in c.allowed_generators]
            if bad:
                return Verdict(False, Reason.UNKNOWN_GENERATOR, f"generators {bad}")
        for g, v in zip(gens, values, strict=True):
            if abs(v) > c.max_abs_pu:
                return Verdict(False, Reason.OUT_OF_BOUNDS, f"{g}: |{v:.4g}| > {c.max_abs_pu:g} pu")
        if c.max_rate_pu_per_s is not None:
            for g, v in zip(gens, values, strict=True):
                prev = self._last_value.get(g)
                if prev is None:
                    continue
                dt = stamp - prev[0]
                dv = abs(v - prev[1])
                if dv > c.max_rate_pu_per_s * max(dt, 0.0) + _EPS:
                    return Verdict(
                        False,
                        Reason.RATE_OF_CHANGE,
                        f"{g}: change {dv:.4g} pu in {dt:.4g} s > {c.max_rate_pu_per_s:g} pu/s",
                    )
        self._last_seq[source] = seq
        self._last_accept_s[source] = now_s
        for g, v in zip(gens, values, strict=True):
            self._last_value[g] = (stamp, v)
        return _ACCEPT

    def reset(self) -> None:
        """Forget sequence, rate and value state (counts in the log are kept)."""
        self._rate = _RateCounter(self.config.rate_window_s)
        self._last_seq.clear()
        self._last_accept_s.clear()
        self._last_value.clear()


# --------------------------------------------------------------------------------------------
# PMU frames
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameGuardConfig:
    """Plausibility checks on PMU frames (a TOML table ``[defence.frames]``, say).

    Attributes
    ----------
    allowed_pmus : tuple of int or None
        PMU ids accepted (C37.118 IDCODE; the core frame's ``pmu_id`` is compared as a string
        too); None accepts any.
    frequency_min_hz, frequency_max_hz : float
        Plausible frequency range (Hz).
    max_abs_rocof_hz_per_s : float or None
        Plausible |ROCOF| bound (Hz/s); None disables.
    magnitude_min_pu, magnitude_max_pu : float
        Plausible voltage magnitude range (pu). Keep the lower bound below the deepest
        legitimate fault sag.
    max_angle_jump_rad : float or None
        Largest plausible change of the voltage angle between consecutive frames of one PMU
        (rad, wrapped to [-pi, pi]); larger jumps are flagged as possible false data. None
        disables.
    stale_s : float
        A frame whose time tag is older than this on the receiver's clock is stale.
    future_tolerance_s : float
        A time tag ahead of the receiver's clock by more than this is rejected.
    require_increasing_seq : bool
        Reject frames whose sequence number is not above the last accepted one of that PMU.
    seq_reset_after_s : float or None
        As for commands: after this long without an accepted frame, a lower sequence number
        is accepted (a restarted PMU).
    max_per_s : float or None
        Flood limit: frames per second per PMU (e.g. twice the reporting rate). None disables.
    rate_window_s : float
        Window of the flood limit (s).
    """

    allowed_pmus: tuple[int, ...] | None = None
    frequency_min_hz: float = 55.0
    frequency_max_hz: float = 65.0
    max_abs_rocof_hz_per_s: float | None = 10.0
    magnitude_min_pu: float = 0.0
    magnitude_max_pu: float = 1.5
    max_angle_jump_rad: float | None = 0.5
    stale_s: float = 0.5
    future_tolerance_s: float = 0.05
    require_increasing_seq: bool = True
    seq_reset_after_s: float | None = 2.0
    max_per_s: float | None = 240.0
    rate_window_s: float = 1.0

    def __post_init__(self) -> None:
        if not self.frequency_min_hz < self.frequency_max_hz:
            msg = (
                "defence.frames: field 'frequency_min_hz' must be below 'frequency_max_hz', got "
                f"{self.frequency_min_hz!r} and {self.frequency_max_hz!r}"
            )
            raise ValueError(msg)
        if not self.magnitude_min_pu < self.magnitude_max_pu:
            msg = (
                "defence.frames: field 'magnitude_min_pu' must be below 'magnitude_max_pu', got "
                f"{self.magnitude_min_pu!r} and {self.magnitude_max_pu!r}"
            )
            raise ValueError(msg)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FrameGuardConfig:
        """Build from a TOML/JSON table; errors name the field and the value."""
        return _from_dict(cls, d, "defence.frames")


@dataclass(frozen=True)
class _FrameView:
    pmu_id: str
    t_s: float
    magnitude: float
    angle: float
    frequency: float
    rocof: float
    others: tuple[float, ...]
    seq: int


def _view(frame: Any) -> _FrameView:
    """Common view of a wire ``PhasorFrame`` message and a core ``_pmu.PhasorFrame``."""
    if hasattr(frame, "header"):  # wire message
        return _FrameView(
            str(int(frame.pmu_id)),
            _stamp_s(frame.header.stamp),
            float(frame.voltage_magnitude),
            float(frame.voltage_angle),
            float(frame.frequency),
            float(frame.rocof),
            tuple(
                float(x)
                for seq in (
                    frame.current_magnitude,
                    frame.current_angle,
                    frame.active_power,
                    frame.reactive_power,
                )
                for x in seq
            ),
            int(frame.seq),
        )
    v = complex(frame.voltage)
    others: Iterable[float] = (
        *(abs(complex(i)) for i in frame.currents),
        *(float(x) for x in frame.p),
        *(float(x) for x in frame.q),
    )
    return _FrameView(
        str(frame.pmu_id),
        float(frame.t_meas),
        abs(v),
        cmath.phase(v) if math.isfinite(v.real) and math.isfinite(v.imag) else math.nan,
        float(frame.frequency),
        float(frame.rocof),
        tuple(others),
        int(frame.seq),
    )


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class FrameGuard:
    """Accept or reject PMU frames (see :class:`FrameGuardConfig`).

    Parameters
    ----------
    config : FrameGuardConfig, optional
        The checks.
    log : RejectionLog, optional
        Where rejections are counted (a new one by default).
    name : str
        Guard name in the log.
    """

    def __init__(
        self,
        config: FrameGuardConfig | None = None,
        log: RejectionLog | None = None,
        name: str = "frames",
    ) -> None:
        self.config = config or FrameGuardConfig()
        self.log = log if log is not None else RejectionLog()
        self.name = name
        self._allowed = (
            None if self.config.allowed_pmus is None else {str(i) for i in self.config.allowed_pmus}
        )
        self._rate = _RateCounter(self.config.rate_window_s)
        self._last_seq: dict[str, int] = {}
        self._last_accept_s: dict[str, float] = {}
        self._last_angle: dict[str, float] = {}

    def check(self, frame: Any, now_s: float) -> Verdict:
        """Check one frame; count and log a rejection.

        Parameters
        ----------
        frame : PhasorFrame
            The wire message (``wadc_ros._msgs.PhasorFrame``) or the core frame
            (``wadc_ros._pmu.PhasorFrame``).
        now_s : float
            The receiver's clock (s), on the same time base as the time tags.

        Returns
        -------
        Verdict
            Truthy if accepted.
        """
        view = _view(frame)
        verdict = self._check(view, now_s)
        if verdict.accepted:
            self.log.accepted[self.name] += 1
        else:
            assert verdict.reason is not None
            self.log.reject(self.name, f"pmu {view.pmu_id}", verdict.reason, verdict.detail, now_s)
        return verdict

    def _check(self, f: _FrameView, now_s: float) -> Verdict:
        c = self.config
        if self._allowed is not None and f.pmu_id not in self._allowed:
            return Verdict(False, Reason.UNKNOWN_PMU, f"pmu id {f.pmu_id} not allowed")
        if c.max_per_s is not None:
            n = self._rate.arrive(f.pmu_id, now_s)
            if n > c.max_per_s * c.rate_window_s:
                return Verdict(False, Reason.RATE_LIMITED, f"{n} frames in {c.rate_window_s:g} s")
        values = (f.t_s, f.magnitude, f.angle, f.frequency, f.rocof, *f.others)
        if not all(math.isfinite(x) for x in values):
            return Verdict(False, Reason.NOT_FINITE, "NaN or infinity in the frame")
        age = now_s - f.t_s
        if age > c.stale_s + _EPS:
            return Verdict(False, Reason.STALE, f"age {age:.3f} s > {c.stale_s:g} s")
        if -age > c.future_tolerance_s + _EPS:
            return Verdict(False, Reason.FUTURE, f"time tag {-age:.3f} s ahead")
        if c.require_increasing_seq:
            last = self._last_seq.get(f.pmu_id)
            if last is not None and f.seq <= last:
                quiet = now_s - self._last_accept_s.get(f.pmu_id, now_s)
                if c.seq_reset_after_s is None or quiet < c.seq_reset_after_s:
                    return Verdict(
                        False, Reason.REPLAYED_SEQ, f"seq {f.seq} <= last accepted {last}"
                    )
        if not c.frequency_min_hz <= f.frequency <= c.frequency_max_hz:
            return Verdict(
                False,
                Reason.FREQUENCY_RANGE,
                f"{f.frequency:.4f} Hz outside [{c.frequency_min_hz:g}, {c.frequency_max_hz:g}]",
            )
        if c.max_abs_rocof_hz_per_s is not None and abs(f.rocof) > c.max_abs_rocof_hz_per_s:
            return Verdict(
                False, Reason.ROCOF_RANGE, f"|{f.rocof:.4g}| > {c.max_abs_rocof_hz_per_s:g} Hz/s"
            )
        if not c.magnitude_min_pu <= f.magnitude <= c.magnitude_max_pu:
            return Verdict(
                False,
                Reason.MAGNITUDE_RANGE,
                f"{f.magnitude:.4f} pu outside [{c.magnitude_min_pu:g}, {c.magnitude_max_pu:g}]",
            )
        prev = self._last_angle.get(f.pmu_id)
        # The angle of every frame that got this far becomes the reference, so a step of
        # false data is flagged once, at the step (and again where it is removed).
        self._last_angle[f.pmu_id] = f.angle
        if c.max_angle_jump_rad is not None and prev is not None:
            jump = _wrap(f.angle - prev)
            if abs(jump) > c.max_angle_jump_rad:
                return Verdict(
                    False,
                    Reason.ANGLE_JUMP,
                    f"angle jumped {jump:+.4f} rad > {c.max_angle_jump_rad:g} rad",
                )
        self._last_seq[f.pmu_id] = f.seq
        self._last_accept_s[f.pmu_id] = now_s
        return _ACCEPT
