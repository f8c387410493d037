"""The mocap stream's state, a pure step per frame and per watchdog tick.

``on_frame(state, t_rx_s, t_lab_s, solved, params) -> (state, due, event)``: ``solved`` is
False when the lab sent a frame without the body (occluded); ``due`` says a fix of this frame
is to go to the autopilot now (the stream thinned to ``forward_rate_hz``), and only then is the
frame converted, and handed to ``on_fix(state, fix, params) -> (state, event)`` (the jump test
and the reset counter); ``event`` is a line for the flight's log on a change, else None.
``on_tick(state, t_s, params)`` notices a stream gone quiet and judges the frame rate.

Two clocks: ``t_rx_s`` is the companion's (when a frame arrived: forwarding, staleness, the
frame rate), ``t_lab_s`` the lab's own capture time from the frame (how long the body was
missing, how fast it moved). They tick together in a lab; a simulator running slower than real
time ticks the lab's clock with its physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum


class MocapStatus(Enum):
    WAITING = "waiting"  # no frame with the body yet
    TRACKING = "tracking"  # the body solved in the latest frame
    OCCLUDED = "occluded"  # frames arrive, the body is not in them (for less than lost_after_s)
    LOST = "lost"  # the body not solved for lost_after_s or more
    STALE = "stale"  # no frame at all for stale_after_s (the lab's system or its network)
    SLOW = "slow"  # tracked, but solved frames come slower than min_rate_hz (a camera dropped out)


@dataclass(frozen=True)
class MocapFix:
    """One solved frame of the body, in the companion's frames."""

    t_rx_s: float  # companion clock when the frame arrived (s)
    t_lab_s: float  # the lab's clock when the frame was captured (s)
    frame_number: int  # the lab's frame counter
    pos_ned_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]  # body FRD -> NED
    rpy_rad: tuple[float, float, float]  # Z-Y-X Euler of the same rotation
    residual_m: float  # the lab's fit residual (NaN: not reported)


@dataclass(frozen=True)
class TrackParams:
    forward_rate_hz: float = 100.0  # fixes sent to the autopilot at most this often
    lost_after_s: float = 0.2  # the body missing this long is LOST
    stale_after_s: float = 0.1  # no frame at all this long is STALE
    #: a fix farther than this from the last one, plus ``max_speed_m_s`` times the gap, is a jump
    #: (a marker swap or a re-solved body): the reset counter moves so the estimator resets
    jump_m: float = 0.05
    max_speed_m_s: float = 3.0
    min_rate_hz: float = 60.0  # solved frames per second below this (over RATE_WINDOW_S): SLOW


@dataclass(frozen=True)
class TrackState:
    status: MocapStatus = MocapStatus.WAITING
    last_fix: MocapFix | None = None
    last_frame_s: float = -math.inf  # companion time of the last frame of any kind
    last_frame_lab_s: float = -math.inf  # the lab's time of that frame
    last_solved_lab_s: float = math.nan  # the lab's time of the last frame with the body
    next_forward_s: float = -math.inf  # the forwarding clock: a fix is sent once it is due
    missing_since_lab_s: float = math.nan  # the lab's time of the first frame without the body in this gap
    reset_counter: int = 0  # MAVLink's 0-255 counter: moves on a jump
    frames: int = 0
    solved: int = 0
    forwarded: int = 0
    jumps: int = 0
    occlusions: int = 0  # times the body went missing (short ones are counted, not logged)
    losses: int = 0  # times the body was LOST
    stale_spells: int = 0  # times the stream went STALE
    longest_gap_s: float = 0.0  # longest time without a solved frame
    slow_spells: int = 0  # times the frame rate fell below min_rate_hz
    window_t0_s: float = math.nan  # the frame-rate window: its start and the solved count then
    window_solved0: int = 0
    rate_hz: float = math.nan  # solved frames per second over the last window


#: changes of status not worth a log line each (a short occlusion and its end): counted only
_QUIET = {(MocapStatus.TRACKING, MocapStatus.OCCLUDED), (MocapStatus.OCCLUDED, MocapStatus.TRACKING)}
#: the frame rate is judged over this long (s)
RATE_WINDOW_S = 0.5


def _status(state: TrackState, status: MocapStatus, why: str) -> tuple[dict, str | None]:
    """The fields a change of status sets (none when it stays), and its log line."""
    was = state.status
    if was is status:
        return {}, None
    fields = {"status": status}
    if status is MocapStatus.LOST:
        fields["losses"] = state.losses + 1
    elif status is MocapStatus.STALE:
        fields["stale_spells"] = state.stale_spells + 1
    elif status is MocapStatus.OCCLUDED:
        fields["occlusions"] = state.occlusions + 1
    elif status is MocapStatus.SLOW:
        fields["slow_spells"] = state.slow_spells + 1
    return fields, None if (was, status) in _QUIET else f"mocap: {was.value} -> {status.value} ({why})"


def on_frame(state: TrackState, t_rx_s: float, t_lab_s: float, solved: bool,
             params: TrackParams) -> tuple[TrackState, bool, str | None]:
    was = state.status
    if not solved:
        since = t_lab_s if math.isnan(state.missing_since_lab_s) else state.missing_since_lab_s
        gone = t_lab_s - since
        if was is MocapStatus.WAITING:
            fields, ev = {}, None
        elif gone >= params.lost_after_s:
            fields, ev = _status(state, MocapStatus.LOST, f"body not solved for {gone:.2f} s")
        elif was is MocapStatus.LOST:
            fields, ev = {}, None
        else:
            fields, ev = _status(state, MocapStatus.OCCLUDED, "body not in the frame")
        return replace(state, frames=state.frames + 1, last_frame_s=t_rx_s, last_frame_lab_s=t_lab_s,
                       missing_since_lab_s=since, **fields), False, ev
    gap = 0.0 if math.isnan(state.last_solved_lab_s) else t_lab_s - state.last_solved_lab_s
    why = "first fix" if was is MocapStatus.WAITING else f"body back after {gap:.2f} s"
    fields, ev = ({}, None) if was is MocapStatus.SLOW else _status(state, MocapStatus.TRACKING, why)
    due = t_rx_s >= state.next_forward_s - 1e-4
    # the forwarding clock advances by one period (so 240 Hz frames thin to 100 Hz on average,
    # not to every third frame), but never runs more than a period behind (no burst after a gap)
    nxt = max(state.next_forward_s + 1.0 / params.forward_rate_hz, t_rx_s) if due else state.next_forward_s
    return replace(state, frames=state.frames + 1, solved=state.solved + 1, last_frame_s=t_rx_s,
                   last_frame_lab_s=t_lab_s, last_solved_lab_s=t_lab_s, missing_since_lab_s=math.nan,
                   longest_gap_s=max(state.longest_gap_s, gap), next_forward_s=nxt, **fields), due, ev


def on_fix(state: TrackState, fix: MocapFix, params: TrackParams) -> tuple[TrackState, str | None]:
    """A due frame's fix, about to be forwarded: a fix farther from the last forwarded one than
    ``jump_m`` plus ``max_speed_m_s`` times the lab's time between them is a jump (a marker swap,
    a body solved anew), and the reset counter moves so the firmware resets its vision states."""
    last = state.last_fix
    moved = math.dist(fix.pos_ned_m, last.pos_ned_m) if last is not None else 0.0
    jumped = last is not None and moved > params.jump_m + params.max_speed_m_s * (fix.t_lab_s - last.t_lab_s)
    rc = (state.reset_counter + jumped) % 256
    ev = f"mocap: jump of {moved:.3f} m: reset counter {rc}" if jumped else None
    return replace(state, last_fix=fix, forwarded=state.forwarded + 1, reset_counter=rc,
                   jumps=state.jumps + jumped), ev


def lost_for_s(state: TrackState, now_s: float) -> float:
    """How long the body has been LOST or the stream STALE (s; 0 while tracked, occluded or
    slow): on the lab's clock while its frames come, plus the companion's since the last one."""
    if state.status not in (MocapStatus.LOST, MocapStatus.STALE) or math.isnan(state.last_solved_lab_s):
        return 0.0
    return state.last_frame_lab_s - state.last_solved_lab_s + max(0.0, now_s - state.last_frame_s)


def on_tick(state: TrackState, t_s: float, params: TrackParams) -> tuple[TrackState, str | None]:
    quiet = t_s - state.last_frame_s
    if state.status is not MocapStatus.WAITING and quiet >= params.stale_after_s:
        fields, ev = _status(state, MocapStatus.STALE, f"no frame for {quiet:.2f} s")
        return replace(state, **fields), ev
    if math.isnan(state.window_t0_s):
        return replace(state, window_t0_s=t_s, window_solved0=state.solved), None
    span = t_s - state.window_t0_s
    if span < RATE_WINDOW_S:
        return state, None
    rate = (state.solved - state.window_solved0) / span
    state = replace(state, window_t0_s=t_s, window_solved0=state.solved, rate_hz=rate)
    if state.status is MocapStatus.TRACKING and rate < params.min_rate_hz:
        fields, ev = _status(state, MocapStatus.SLOW, f"{rate:.0f} solved frames/s, below {params.min_rate_hz:g}")
    elif state.status is MocapStatus.SLOW and rate >= params.min_rate_hz:
        fields, ev = _status(state, MocapStatus.TRACKING, f"{rate:.0f} solved frames/s again")
    else:
        return state, None
    return replace(state, **fields), ev


@dataclass(frozen=True)
class SettleParams:
    """Before the companion takes the vehicle: the firmware's estimate within ``within_m`` of the
    lab's fix for ``for_s`` on end (a firmware that has just started fusing the lab is still
    converging, and a take-off then starts the mission from a position it is still moving)."""

    within_m: float = 0.01
    for_s: float = 2.0


@dataclass(frozen=True)
class SettleState:
    first_s: float = math.nan  # autopilot time of the first test
    since_s: float = math.nan  # since when the estimate has been within ``within_m`` (NaN: it is not)
    settled: bool = False


def settle_step(state: SettleState, t_s: float, error_m: float, params: SettleParams) -> SettleState:
    """One cycle of the settle test at autopilot time ``t_s``, with ``error_m`` the estimate's
    distance from the lab's latest fix (NaN: no fix)."""
    first = t_s if math.isnan(state.first_s) else state.first_s
    if not error_m <= params.within_m:
        return SettleState(first, math.nan, False)
    since = t_s if math.isnan(state.since_s) else state.since_s
    return SettleState(first, since, t_s - since >= params.for_s)
