"""The mocap stream's state, a pure step per frame and per watchdog tick.

``on_frame(state, t_rx_s, t_lab_s, fix, params) -> (state, forward, event)``: ``fix`` is None
when the lab sent a frame without the body (occluded); ``forward`` is the fix to send the
autopilot now (the stream thinned to ``forward_rate_hz``) or None; ``event`` a line for the
flight's log on a change of status, else None. ``on_tick(state, t_s, params)`` notices a stream
gone quiet.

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


def _to(state: TrackState, status: MocapStatus, t_s: float, why: str) -> tuple[TrackState, str | None]:
    was = state.status
    if was is status:
        return state, None
    state = replace(state, status=status, losses=state.losses + (status is MocapStatus.LOST),
                    stale_spells=state.stale_spells + (status is MocapStatus.STALE),
                    slow_spells=state.slow_spells + (status is MocapStatus.SLOW),
                    occlusions=state.occlusions + (status is MocapStatus.OCCLUDED))
    return state, None if (was, status) in _QUIET else f"mocap: {was.value} -> {status.value} ({why})"


def on_frame(state: TrackState, t_rx_s: float, t_lab_s: float, fix: MocapFix | None,
             params: TrackParams) -> tuple[TrackState, MocapFix | None, str | None]:
    state = replace(state, frames=state.frames + 1, last_frame_s=t_rx_s, last_frame_lab_s=t_lab_s)
    if fix is None:
        since = state.missing_since_lab_s if not math.isnan(state.missing_since_lab_s) else t_lab_s
        state = replace(state, missing_since_lab_s=since)
        gone = t_lab_s - since
        if state.status is MocapStatus.WAITING:
            return state, None, None
        if gone >= params.lost_after_s:
            state, ev = _to(state, MocapStatus.LOST, t_rx_s, f"body not solved for {gone:.2f} s")
        else:
            state, ev = _to(state, MocapStatus.OCCLUDED, t_rx_s, "body not in the frame")
        return state, None, ev
    last = state.last_fix
    gap = fix.t_lab_s - last.t_lab_s if last is not None else 0.0
    jumped = last is not None and math.dist(fix.pos_ned_m, last.pos_ned_m) > params.jump_m + params.max_speed_m_s * gap
    was = state.status
    state = replace(state, last_fix=fix, solved=state.solved + 1, missing_since_lab_s=math.nan,
                    reset_counter=(state.reset_counter + jumped) % 256, jumps=state.jumps + jumped,
                    longest_gap_s=max(state.longest_gap_s, gap))
    why = "first fix" if was is MocapStatus.WAITING else f"body back after {gap:.2f} s"
    state, ev = (state, None) if was is MocapStatus.SLOW else _to(state, MocapStatus.TRACKING, t_rx_s, why)
    if jumped:
        moved = math.dist(fix.pos_ned_m, last.pos_ned_m)
        ev = (ev + "; " if ev else "mocap: ") + f"jump of {moved:.3f} m: reset counter {state.reset_counter}"
    if not jumped and t_rx_s < state.next_forward_s - 1e-4:
        return state, None, ev
    # the clock advances by one period (so 240 Hz frames thin to 100 Hz on average, not to every
    # third frame), but never runs more than a period behind (no burst after a gap)
    period = 1.0 / params.forward_rate_hz
    due = max(state.next_forward_s + period, t_rx_s)
    return replace(state, next_forward_s=due, forwarded=state.forwarded + 1), fix, ev


def lost_for_s(state: TrackState, now_s: float) -> float:
    """How long the body has been LOST or the stream STALE (s; 0 while tracked, occluded or
    slow): on the lab's clock while its frames come, plus the companion's since the last one."""
    if state.status not in (MocapStatus.LOST, MocapStatus.STALE) or state.last_fix is None:
        return 0.0
    return state.last_frame_lab_s - state.last_fix.t_lab_s + max(0.0, now_s - state.last_frame_s)


def on_tick(state: TrackState, t_s: float, params: TrackParams) -> tuple[TrackState, str | None]:
    quiet = t_s - state.last_frame_s
    if state.status is not MocapStatus.WAITING and quiet >= params.stale_after_s:
        return _to(state, MocapStatus.STALE, t_s, f"no frame for {quiet:.2f} s")
    if math.isnan(state.window_t0_s):
        return replace(state, window_t0_s=t_s, window_solved0=state.solved), None
    span = t_s - state.window_t0_s
    if span < RATE_WINDOW_S:
        return state, None
    rate = (state.solved - state.window_solved0) / span
    state = replace(state, window_t0_s=t_s, window_solved0=state.solved, rate_hz=rate)
    if state.status is MocapStatus.TRACKING and rate < params.min_rate_hz:
        return _to(state, MocapStatus.SLOW, t_s, f"{rate:.0f} solved frames/s, below {params.min_rate_hz:g}")
    if state.status is MocapStatus.SLOW and rate >= params.min_rate_hz:
        return _to(state, MocapStatus.TRACKING, t_s, f"{rate:.0f} solved frames/s again")
    return state, None
