"""The mocap stream's states, step by step, on hand-made frames."""

import math

import pytest

from companion.mocap.track import (
    MocapFix,
    MocapStatus,
    TrackParams,
    TrackState,
    lost_for_s,
    on_fix,
    on_frame,
    on_tick,
)

P = TrackParams(forward_rate_hz=100.0, lost_after_s=0.2, stale_after_s=0.1, jump_m=0.05, max_speed_m_s=3.0)


def fix(t, x=0.0):
    return MocapFix(t, t + 100.0, int(t * 240), (x, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0002)


def step(state, t_rx, t_lab, f):
    """One frame as the service handles it: the frame, then its fix if it is due."""
    state, due, ev = on_frame(state, t_rx, t_lab, f is not None, P)
    events = [ev] if ev is not None else []
    if not due:
        return state, None, events
    state, ev = on_fix(state, f, P)
    return state, f, events + ([ev] if ev is not None else [])


def feed(frames, state=None):
    state = state or TrackState()
    sent, events = [], []
    for t, f in frames:
        state, out, evs = step(state, t, t + 100.0, f)
        sent += [out] if out is not None else []
        events += evs
    return state, sent, events


def test_frames_at_240_hz_are_forwarded_at_100_hz_and_the_first_fix_is_logged():
    frames = [(k / 240, fix(k / 240)) for k in range(240)]
    state, sent, events = feed(frames)
    assert state.status is MocapStatus.TRACKING
    assert events == ["mocap: waiting -> tracking (first fix)"]
    assert 99 <= len(sent) <= 101
    gaps = [b.t_rx_s - a.t_rx_s for a, b in zip(sent, sent[1:], strict=False)]
    assert min(gaps) >= 1 / 240 - 1e-9 and max(gaps) <= 3 / 240 + 1e-9
    assert state.frames == state.solved == 240 and state.forwarded == len(sent)


def test_a_short_occlusion_is_counted_not_logged_and_nothing_is_forwarded_meanwhile():
    frames = [(k / 240, fix(k / 240) if not 10 <= k < 22 else None) for k in range(40)]
    state, sent, events = feed(frames)
    assert events == ["mocap: waiting -> tracking (first fix)"]
    assert state.occlusions == 1 and state.losses == 0
    assert not any(10 / 240 <= f.t_rx_s < 22 / 240 for f in sent)
    assert math.isclose(state.longest_gap_s, 13 / 240, rel_tol=1e-9)


def test_a_body_missing_past_lost_after_s_is_lost_then_back():
    frames = [(k / 240, fix(k / 240) if not 10 <= k < 130 else None) for k in range(140)]
    state, sent, events = feed(frames)
    assert events[1].startswith("mocap: occluded -> lost (body not solved for 0.2")
    assert events[2].startswith("mocap: lost -> tracking (body back after 0.5")
    assert state.losses == 1 and state.status is MocapStatus.TRACKING


def test_a_jump_between_forwarded_fixes_moves_the_reset_counter():
    state, sent, _ = feed([(0.0, fix(0.0)), (0.02, fix(0.02))])
    assert len(sent) == 2
    state, sent2, events = feed([(0.031, fix(0.031, x=0.2))], state)  # 0.2 m in 11 ms
    assert state.reset_counter == 1 and state.jumps == 1
    assert len(sent2) == 1 and events == ["mocap: jump of 0.200 m: reset counter 1"]


def test_a_fast_but_possible_move_after_a_gap_is_not_a_jump():
    state, _, _ = feed([(0.0, fix(0.0)), (0.5, fix(0.5, x=1.0))])  # 1 m in 0.5 s < 0.05 + 3 * 0.5
    assert state.jumps == 0 and state.reset_counter == 0


def test_the_reset_counter_wraps_at_256():
    state = TrackState(status=MocapStatus.TRACKING, last_fix=fix(0.0), reset_counter=255)
    state, _ = on_fix(state, fix(0.001, x=1.0), P)
    assert state.reset_counter == 0 and state.jumps == 1


@pytest.mark.parametrize("quiet_s, stale", [(0.05, False), (0.15, True)])
def test_a_stream_gone_quiet_is_stale(quiet_s, stale):
    state, _, _ = feed([(0.0, fix(0.0))])
    state, ev = on_tick(state, quiet_s, P)
    assert (state.status is MocapStatus.STALE) is stale
    assert (ev is not None and ev.startswith("mocap: tracking -> stale (no frame for")) is stale
    assert state.stale_spells == int(stale)


def test_waiting_is_never_stale_nor_occluded():
    state, _, events = feed([(0.0, None), (0.5, None)])
    assert state.status is MocapStatus.WAITING and events == []
    state, ev = on_tick(state, 10.0, P)
    assert state.status is MocapStatus.WAITING and ev is None


def tick_through(state, frames, t_end, dt=0.05):
    """Frames and 20 Hz ticks interleaved in time order -> the state and the events."""
    events, k, t = [], 0, 0.0
    while t <= t_end + 1e-9:
        while k < len(frames) and frames[k][0] <= t:
            state, _, evs = step(state, frames[k][0], frames[k][0] + 100.0, frames[k][1])
            events += evs
            k += 1
        state, ev = on_tick(state, t, P)
        events += [ev] if ev else []
        t += dt
    return state, events


def test_a_frame_rate_that_falls_is_slow_and_recovers():
    # 240 Hz for 1 s, 30 Hz for 1.5 s, 240 Hz again
    times = [k / 240 for k in range(240)] + [1 + k / 30 for k in range(45)] + [2.5 + k / 240 for k in range(480)]
    state, events = tick_through(TrackState(), [(t, fix(t)) for t in times], 4.5)
    slow = [e for e in events if "slow" in e]
    assert slow[0].startswith("mocap: tracking -> slow (") and "below 60" in slow[0]
    assert slow[1].startswith("mocap: slow -> tracking (") and slow[1].endswith("solved frames/s again)")
    assert state.slow_spells == 1 and state.status is MocapStatus.TRACKING
    assert 200 < state.rate_hz < 250


def test_how_long_the_body_was_missing_is_on_the_labs_clock():
    """A simulator at half speed: the lab's 0.5 s outage is 1 s of the companion's time. The
    loss, the gap and the jump test go by the lab's clock; staleness by the companion's."""
    P2 = TrackParams(forward_rate_hz=100.0, lost_after_s=0.2, stale_after_s=0.1, jump_m=0.05, max_speed_m_s=3.0)
    state = TrackState()
    for k in range(480):  # 2 s of companion time, frames captured at 120 Hz of lab time
        t_rx, t_lab = k / 240, k / 480
        missing = 0.1 <= t_lab < 0.6
        state, _, _ = on_frame(state, t_rx, t_lab, not missing, P2)
        if k == 280:  # lab time 0.583: lost for 0.48 s of the lab's, 0.97 s of ours
            assert state.status is MocapStatus.LOST
            assert abs(lost_for_s(state, t_rx) - 0.48) < 0.01
    assert state.status is MocapStatus.TRACKING and abs(state.longest_gap_s - 0.5) < 0.01
    stale, _ = on_tick(state, 2.5, P2)
    assert stale.status is MocapStatus.STALE
    assert abs(lost_for_s(stale, 3.0) - (3.0 - 479 / 240)) < 1e-9  # no frames: the companion's clock


def test_the_estimate_settles_on_the_lab_only_after_for_s_within_m_on_end():
    from companion.mocap.track import SettleParams, SettleState, settle_step

    p = SettleParams(within_m=0.01, for_s=2.0)
    st = SettleState()
    seen = []
    for k in range(600):  # 100 Hz: 3 cm off for 1 s, 0.5 cm for 1.5 s, 2 cm once, then 0.5 cm
        t = k / 100
        err = 0.03 if t < 1.0 else 0.02 if abs(t - 2.5) < 1e-9 else 0.005
        st = settle_step(st, t, err, p)
        seen.append(st.settled)
    first = seen.index(True) / 100
    assert abs(first - 4.51) < 0.011  # the 2 cm at 2.5 s restarted the 2 s
    assert st.first_s == 0.0  # the refusal's clock runs from the first test
    no_fix = settle_step(SettleState(0.0, 1.0, False), 5.0, math.nan, p)
    assert math.isnan(no_fix.since_s) and not no_fix.settled  # no fix
