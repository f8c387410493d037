"""Does the emulated ArduCopter fly the vehicle as the real one did? A closed-loop replay.

The ArduCopter twin of :mod:`sim_bridge.firmware.conformance_closed`. The open-loop replay
(:mod:`sim_bridge.firmware.conformance_ac`) feeds the real body rates into the emulator's loops
and re-sets its attitude target at every ATT record: it checks the arithmetic, not the
feedback. This one closes the loop through the truth plant. Over segments of ``segment_s``:

- a fresh copy of the plant starts from the real flight's truth state (pose, velocity, body
  rates, the rotors at the speeds the real commands of that frame ask for), with the real arm
  motion prescribed (the truth log's joint angles);
- the emulator's ArduCopter loops (:mod:`sim_bridge.autopilot.arducopter_att`: INS gyro filter at
  the physics rate, rate input shaping and attitude-target integration, rate PIDs, the
  AP_MotorsMatrix mixer at ``SCHED_LOOP_RATE``) start from the memory the open-loop pass built up
  to that instant, and fly the companion's setpoints of the real flight on the plant's own
  rates, with no re-anchoring inside the segment;
- the attitude they see is the plant's plus the real EKF's error of that instant (ATT against
  the truth); the gyro they see is the plant's rates. ArduPilot's SITL resamples the gyro it is
  sent to its own IMU rate and adds noise of its own, so the noise its loop saw is not in any
  record: drawing the physics backend's seeded noise again made the replay worse (rate error
  0.68 -> 0.89 of the real rate), so none is added, and the comparison that counts is below
  5 Hz, as in the open-loop replay;
- what they output reaches the plant the bench's output delay later (the open-loop replay's
  best delay); until then the plant gets the real commands, which were already on their way.

Body rates and rotor torque are compared with the real ones over each segment. Reads files
only; imports nothing from the companion's control code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.signal import butter, filtfilt

from aerial_common.arm_types import ArmJointState
from aerial_common.frames import R_from_quat_wxyz, quat_wxyz_from_rpy, rpy_from_R
from sim_bridge.autopilot import arducopter_att as att
from sim_bridge.firmware.conformance import ConformanceError
from sim_bridge.firmware.conformance_ac import (
    AcInputs,
    AcReplayResult,
    _start_memory,
    ac_inputs,
    attitude_targets_relative,
    replay_arducopter,
)
from sim_bridge.firmware.conformance_closed import ClosedLoopResult, truth_state
from sim_bridge.plant.plant import PlantInputs, PlantParams, RotorCommand, plant_step
from sim_bridge.plant.rotors import mix

#: the band the comparison below it is made in (the arm's motion and the loops' response)
LOWPASS_HZ = 5.0


def replay_arducopter_closed_loop(flight_out: Path, vehicle_path: Path,
                                  window_s: tuple[float, float] = (10.0, 40.0), segment_s: float = 2.0,
                                  open_loop: AcReplayResult | None = None,
                                  progress: Callable[[int, int], None] | None = None,
                                  inputs: AcInputs | None = None) -> ClosedLoopResult:
    """Replay one ArduCopter ``firmware-flight`` folder closed loop through the emulator's
    ArduCopter loops and the truth plant, in segments of ``segment_s`` over ``window_s``.
    ``open_loop``: this flight's open-loop replay, if already run (its lag and output delay);
    ``progress(i, n)``: called before segment i of n; ``inputs``: the flight's
    :func:`~sim_bridge.firmware.conformance_ac.ac_inputs`, if already read (the truth log and the
    dataflash log are read once for both replays)."""
    from aerial_common.vehicle import (
        load_vehicle,  # the vehicle file's reader (shared value types)
    )

    flight_out = Path(flight_out)
    inp = inputs if inputs is not None else ac_inputs(flight_out, vehicle_path)
    ol = open_loop if open_loop is not None else replay_arducopter(flight_out, vehicle_path, window_s, inputs=inp)
    lag, delay = ol.lag_frames, ol.out_delay_frames
    g, factors, tmax, store = inp.gains, inp.factors, inp.tmax_n, inp.store
    t_ap, tm, sp, thr = inp.setpoints
    T, w_true, tq_real, tr = inp.T, inp.w, inp.tq_real, inp.truth
    frame_s = ol.frame_s
    if not segment_s >= 2 * delay * frame_s:
        raise ConformanceError(f"segment_s must be >= twice the output delay ({2 * delay * frame_s:.3f} s)")
    vehicle = load_vehicle(vehicle_path)
    plant = PlantParams(vehicle, actuator_mode="rotors", joint_mode="prescribed", ground_z_ned_m=None)
    k_thrust = plant.rotors.params.thrust_coeff_n_per_rad2_s2
    q_arm = np.stack([tr[f"q{i}_rad"] for i in range(1, vehicle.arm.n_joints + 1)], axis=1)
    dq_arm = np.gradient(q_arm, T, axis=0)
    ddq_arm = np.gradient(dq_arm, T, axis=0)
    est, target_rel = inp.facts["att"], attitude_targets_relative(inp.facts)
    mix_ratio = float(store["ATC_THR_MIX_MAX"])
    hover = float(store["MOT_THST_HOVER"])
    loop_s = 1.0 / g.loop_hz

    t_start = t_ap[0] - tm[0]
    run = np.nonzero((T >= t_ap[0]) & (T <= t_start + window_s[1]))[0]
    if len(run) < 100:
        raise ConformanceError(f"{flight_out}: the truth log does not cover the window {window_s}")
    j = np.clip(np.searchsorted(t_ap, T - lag * frame_s, side="right") - 1, 0, len(t_ap) - 1)
    seg = int(round(segment_s / frame_s))
    starts = [k for k in run if T[k] >= t_start + window_s[0]][::seg]
    starts = [k for k in starts if k + seg + 1 < run[-1]]
    if not starts:
        raise ConformanceError(f"{flight_out}: no whole segment of {segment_s} s in the window {window_s}")

    def loop_tick(mem, q_body, gyro, k):
        rate_tgt, _, sc, mem = att.input_rate_bf(sp[j[k]], q_body, gyro, g, mem, loop_s)
        rpy, mem = att.rate_pids(rate_tgt, gyro, g, mem, loop_s, sc)
        throttle = att.boosted_throttle(float(thr[j[k]]), q_body)
        frac, limit = att.mix(rpy, throttle, factors, g, att.throttle_avg_max(throttle, mix_ratio, hover))
        return att.rotor_thrust_fraction(att.thrust_to_actuator(frac, g)) * tmax, replace(mem, limit=limit)

    # the open-loop pass (the real rates and attitude, the target re-set at each ATT record):
    # the loops' memory and their loop clock at each segment start
    mems, mem, next_t, held = {}, _start_memory(inp.facts, T[run[0]]), T[run[0]], None
    n_att = int(np.searchsorted(est[:, 0], T[run[0]]))
    want = set(starts)
    for k in run:
        if k in want:
            mems[k] = (mem, next_t, held)
        gyro, mem = att.gyro_filter(w_true[k], g, mem, 1.0 / frame_s)
        if T[k] >= next_t - 1e-9:
            next_t += loop_s
            if n_att < len(est) and T[k] >= est[n_att, 0]:
                mem = replace(mem, att_target=att.q_mul(inp.quat[k], target_rel[n_att]))
                while n_att < len(est) and T[k] >= est[n_att, 0]:
                    n_att += 1
            held, mem = loop_tick(mem, inp.quat[k], gyro, k)

    e_rate, e_tq, r_rate, r_tq, seg_rate, seg_tq, e_rate_lo, e_tq_lo, seg_att = [], [], [], [], [], [], [], [], []
    b_lo, a_lo = butter(2, LOWPASS_HZ / (0.5 / frame_s))
    rms = lambda x: np.sqrt(np.mean(x ** 2, axis=0))  # noqa: E731
    for i_seg, k0 in enumerate(starts):
        if progress is not None:
            progress(i_seg, len(starts))
        st = truth_state(tr, k0, plant, q_arm, dq_arm)
        # the loops' memory and their last output (held until their next tick) at the segment start
        mem, next_t, held = mems[k0]
        out = np.zeros((seg, plant.rotors.count))  # the emulator's per-rotor thrust (N) of each frame
        w_emu, tq_emu, rpy_emu = np.empty((seg, 3)), np.empty((seg, 3)), np.empty((seg, 3))
        for n in range(seg):
            k = k0 + n  # the row the loop sees (the state before this frame's step)
            kn = k + 1  # the frame stepped, and the truth row it ends on
            rates = st.rigid.rates_frd_rad_s
            gyro, mem = att.gyro_filter(rates, g, mem, 1.0 / frame_s)  # no noise: module docstring
            if T[k] >= next_t - 1e-9:
                next_t += loop_s
                rpy = rpy_from_R(R_from_quat_wxyz(st.rigid.quat_wxyz)) + inp.est_offset_rpy[k]
                held, mem = loop_tick(mem, quat_wxyz_from_rpy(rpy), gyro, k)
            out[n] = held
            # this frame's command: the emulator's of `delay` frames ago (the open-loop replay's
            # delay counts from the row the output was computed on to the row it flew in), or
            # the real one still in the pipe
            if n + 1 >= delay:
                thrusts = out[n + 1 - delay]
                cmd = np.sqrt(np.maximum(thrusts, 0.0) / k_thrust)
                tq_emu[n] = inp.allocation[1:4] @ thrusts
            else:
                cmd = mix(plant.rotors, float(tr["thrust_cmd_n"][kn]), tq_real[kn])
                tq_emu[n] = tq_real[kn]
            joints = ArmJointState(q_arm[k], dq_arm[k], ddq_arm[k])
            st = plant_step(st, PlantInputs(RotorCommand(cmd), joints), plant, frame_s)
            w_emu[n] = st.rigid.rates_frd_rad_s
            rpy_emu[n] = rpy_from_R(R_from_quat_wxyz(st.rigid.quat_wxyz))
        ks = np.arange(k0, k0 + seg) + 1
        rpy_real = np.stack([tr["roll_rad"][ks], tr["pitch_rad"][ks], tr["yaw_rad"][ks]], axis=1)
        seg_att.append(np.abs(np.angle(np.exp(1j * (rpy_emu[-1] - rpy_real[-1])))))
        cmp_ = slice(delay - 1, seg)  # from the first frame the emulator's own output flies
        dw, dtq = (w_emu - w_true[ks])[cmp_], (tq_emu - tq_real[ks])[cmp_]
        e_rate.append(dw)
        e_tq.append(dtq)
        # the difference low-passed (zero phase, per segment): the arm's and the loops' band.
        # Filtering the difference rather than each signal keeps the segment's edges (where the
        # signals' offsets would start the filter's transient) out of the figure
        e_rate_lo.append(filtfilt(b_lo, a_lo, dw, axis=0))
        e_tq_lo.append(filtfilt(b_lo, a_lo, dtq, axis=0))
        r_rate.append(w_true[ks][cmp_])
        r_tq.append(tq_real[ks][cmp_])
        seg_rate.append(rms(dw) / np.maximum(rms(w_true[ks][cmp_]), 1e-9))
        seg_tq.append(rms(dtq) / np.maximum(rms(tq_real[ks][cmp_]), 1e-9))
    pooled = lambda x: np.sqrt(np.mean(np.concatenate(x) ** 2, axis=0))  # noqa: E731
    return ClosedLoopResult(pooled(e_rate) / np.maximum(pooled(r_rate), 1e-9),
                            pooled(e_tq) / np.maximum(pooled(r_tq), 1e-9), pooled(r_rate), pooled(r_tq),
                            np.array(seg_rate), np.array(seg_tq), segment_s, lag, window_s, frame_s=frame_s,
                            out_delay_frames=delay, gyro_noise="none",
                            rate_rel_rms_error_below_5hz=pooled(e_rate_lo) / np.maximum(pooled(r_rate), 1e-9),
                            torque_rel_rms_error_below_5hz=pooled(e_tq_lo) / np.maximum(pooled(r_tq), 1e-9),
                            segment_end_attitude_error_rad=np.array(seg_att))
