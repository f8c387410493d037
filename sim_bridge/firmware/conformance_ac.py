"""Does the emulated ArduCopter do what the real one did? An open-loop replay.

The ArduCopter twin of :mod:`sim_bridge.firmware.conformance`. A real ArduCopter flight
(``sim-bridge firmware-flight arducopter``) leaves the body-rate targets and thrust the companion
sent (its flight log), the attitude and body rates the plant had and the torque the firmware's
motor outputs asked of the rotors (the physics' truth log, one row per JSON frame), and the
firmware's own parameter values (the PARM records of its dataflash log). The replay runs the
emulator's ArduCopter path (:mod:`sim_bridge.autopilot.arducopter_att`: attitude-target
integration, rate PIDs, INS gyro filter, mixer) on those inputs, one main loop per
``SCHED_LOOP_RATE`` tick of the physics clock, with the firmware's parameters, and compares the
torque it computes with the real torque.

Everything else (estimator, position loop, companion) is taken out: the plant trajectory is the
real one. The attitude is the plant's true attitude plus the firmware's estimation error (its ATT
records, 10 Hz), and the attitude target is set to the firmware's own target (relative to its
estimate) at each ATT record: between records the emulator integrates it. Without that the
target of an open-loop replay drifts from the real one and the comparison measures the drift.
Two delays are searched, each reported: ``lag``, the frames from the companion's stamp to the
firmware acting on a setpoint (its GUIA records put it at 4 ms), and ``out_delay``, the frames
from the firmware's output to the torque in the truth log (its RATE records against the truth
put it at about 30 ms on the SITL bench: measured, source not found). Reads files only;
imports nothing from the companion's control code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sim_bridge.autopilot import arducopter_att as att
from sim_bridge.autopilot.params import ARDUCOPTER_PARAMS, ParamStore
from sim_bridge.firmware.conformance import AXES, ConformanceError, flight_record, setpoint_log
from sim_bridge.plant.rotors import rotor_geometry


@dataclass(frozen=True)
class AcReplayResult:
    """Per axis (roll, pitch, yaw): RMS of emulated-minus-real torque over the real torque's RMS;
    the least-squares gain real / emulated; the real torque's RMS (N m); the lag (frames, s)."""

    rel_rms_error: np.ndarray
    gain_real_over_emulated: np.ndarray
    real_rms_nm: np.ndarray
    lag_frames: int
    frame_s: float
    window_s: tuple[float, float]
    params_from_log: int
    out_delay_frames: int = 0  # frames from the firmware's output to the plant's torque
    #: the relative error of both torques low-passed at 5 Hz (zero phase): the arm's and the
    #: loops' band, insensitive to a few ms of timing jitter between the two records
    rel_rms_error_below_5hz: np.ndarray | None = None
    gain_below_5hz: np.ndarray | None = None  # the least-squares gain real / emulated of those
    #: (time s, emulated (n, 3), real (n, 3)) torque over the window, N m, for plots
    series: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def as_dict(self) -> dict:
        low = (dict(zip(AXES, np.round(self.rel_rms_error_below_5hz, 4).tolist()))
               if self.rel_rms_error_below_5hz is not None else None)
        return {"rel_rms_error": dict(zip(AXES, np.round(self.rel_rms_error, 4).tolist())),
                "rel_rms_error_below_5hz": low,
                "gain_below_5hz": (dict(zip(AXES, np.round(self.gain_below_5hz, 4).tolist()))
                                   if self.gain_below_5hz is not None else None),
                "gain_real_over_emulated": dict(zip(AXES, np.round(self.gain_real_over_emulated, 4).tolist())),
                "real_rms_nm": dict(zip(AXES, np.round(self.real_rms_nm, 5).tolist())),
                "lag_ms": round(self.lag_frames * self.frame_s * 1e3, 2),
                "out_delay_ms": round(self.out_delay_frames * self.frame_s * 1e3, 2),
                "window_mission_s": list(self.window_s),
                "params_from_log": self.params_from_log}


def firmware_log_values(bin_path: Path) -> tuple[dict[str, float], dict]:
    """(parameters, facts) from an ArduPilot dataflash log: the PARM records (the last value of
    each name); the first BAT voltage (V) and BARO altitude AMSL (m); ``att``: the ATT records
    (n, 7) time (s since boot), roll, pitch, yaw of the firmware's attitude estimate and of its
    attitude target (rad); ``pid_i``: per PIDR / PIDP / PIDY the (n, 2) time, integrator."""
    from pymavlink import DFReader

    try:
        log = DFReader.DFReader_binary(str(bin_path), zero_time_base=True)
    except (OSError, ValueError) as exc:
        raise ConformanceError(f"{bin_path}: not a readable dataflash log ({exc})") from exc
    params: dict[str, float] = {}
    facts: dict[str, float] = {}
    att_rows: list[tuple[float, ...]] = []
    pid_rows: dict[str, list[tuple[float, float]]] = {}
    while True:
        m = log.recv_match(type=["PARM", "BAT", "BARO", "ATT", "PIDR", "PIDP", "PIDY"])
        if m is None:
            break
        kind = m.get_type()
        if kind in ("PIDR", "PIDP", "PIDY"):
            pid_rows.setdefault(kind, []).append((m.TimeUS * 1e-6, float(m.I)))
        elif kind == "ATT":
            att_rows.append((m.TimeUS * 1e-6, *(math.radians(v) for v in (m.Roll, m.Pitch, m.Yaw, m.DesRoll,
                                                                           m.DesPitch, m.DesYaw))))
        elif kind == "PARM":
            params[m.Name] = float(m.Value)
        elif kind == "BAT" and "volts" not in facts and m.Volt > 0:
            facts["volts"] = float(m.Volt)
        elif kind == "BARO" and "alt_amsl_m" not in facts:
            facts["alt_amsl_m"] = float(m.AltAMSL)
    if not params:
        raise ConformanceError(f"{bin_path}: no PARM records")
    facts["att"] = np.array(att_rows).reshape(-1, 7)
    facts["pid_i"] = {k: np.array(v).reshape(-1, 2) for k, v in pid_rows.items()}
    return params, facts


def isa_density_ratio(alt_amsl_m: float) -> float:
    """ISA troposphere density over sea level's: (1 - L h / T0)^(g M / (R L) - 1)."""
    return (1.0 - 0.0065 * alt_amsl_m / 288.15) ** 4.2559


def _quat_from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(yaw / 2), np.sin(yaw / 2))
    return np.stack((cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy), axis=1)


@dataclass(frozen=True, eq=False)
class AcInputs:
    """What a replay of one ArduCopter flight needs, read once: the parameter store with the
    firmware's own values (``params_from_log`` of them), its gains, the frame's geometry, motor
    factors and per-rotor thrust, the dataflash facts, the truth log's time (n,), body rates
    (n, 3), the attitude the firmware flew by (truth + its estimate's error, (n, 4) w x y z) and
    the estimate's error as Euler offsets (n, 3), the real torque (n, 3) and the companion's
    setpoint log."""

    store: ParamStore
    params_from_log: int
    gains: att.AcGains
    allocation: np.ndarray
    factors: np.ndarray
    tmax_n: float
    facts: dict
    truth: dict
    T: np.ndarray
    w: np.ndarray
    quat: np.ndarray
    est_offset_rpy: np.ndarray
    tq_real: np.ndarray
    setpoints: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # t_ap, tm, rates, thrust


def ac_inputs(flight_out: Path, vehicle_path: Path, density_ratio: float | None = None) -> AcInputs:
    import pyarrow.csv as pacsv

    from aerial_common.vehicle import (
        load_vehicle,  # the vehicle file's reader (shared value types)
    )

    flight_out = Path(flight_out)
    flight_record(flight_out, "arducopter")
    bins = sorted((flight_out / "firmware_log").glob("*.BIN"))
    if not bins:
        raise ConformanceError(f"{flight_out}/firmware_log: no dataflash .BIN log")
    fw_params, facts = firmware_log_values(bins[-1])
    store = ParamStore(ARDUCOPTER_PARAMS)
    used = 0
    for name, v in fw_params.items():
        if name in store.values:
            store.values[name] = v
            used += 1
    if "volts" in facts:
        store.values["SIM_BATT_VOLTAGE"] = facts["volts"]
    rho = isa_density_ratio(facts.get("alt_amsl_m", 0.0)) if density_ratio is None else density_ratio
    store.values["SIM_AIR_DENSITY_RATIO"] = rho
    g = att.AcGains.from_params(store)
    geom = rotor_geometry(load_vehicle(vehicle_path).rotors)
    A = geom.allocation

    tr = pacsv.read_csv(flight_out / "truth.csv").to_pydict()
    T = np.asarray(tr["t_s"])
    w = np.stack([np.asarray(tr[c]) for c in ("p_frd_rad_s", "q_frd_rad_s", "r_frd_rad_s")], axis=1)
    # the attitude the firmware flew by: the truth plus the estimate's error (ATT - truth at the
    # ATT records, 10 Hz, interpolated): its EKF yaw wanders by degrees from the truth, and the
    # vehicle turns with it
    eul = [np.asarray(tr[c]) for c in ("roll_rad", "pitch_rad", "yaw_rad")]
    est = facts["att"]
    offs = np.zeros((len(T), 3))
    if len(est) > 10:
        k = np.clip(np.searchsorted(T, est[:, 0]), 0, len(T) - 1)
        for a in range(3):
            off = np.angle(np.exp(1j * (est[:, 1 + a] - eul[a][k])))
            offs[:, a] = np.interp(T, est[:, 0], off)
    quat = _quat_from_euler(*(eul[a] + offs[:, a] for a in range(3)))
    tq_real = np.stack([np.asarray(tr[f"torque_cmd_{a}_nm"]) for a in "xyz"], axis=1)
    return AcInputs(store, used, g, A, att.motor_factors(A), geom.params.max_thrust_per_rotor_n, facts,
                    {k: np.asarray(v) for k, v in tr.items() if k != "mode"}, T, w, quat, offs, tq_real,
                    setpoint_log(flight_out))


def attitude_targets_relative(facts: dict) -> list[np.ndarray]:
    """The firmware's attitude target relative to its estimate at each ATT record (w x y z)."""
    est = facts["att"]
    q_est, q_des = (_quat_from_euler(*(est[:, c] for c in cols)) for cols in ((1, 2, 3), (4, 5, 6)))
    return [att.q_mul(att.q_inv(a), b) for a, b in zip(q_est, q_des)]


def replay_arducopter(flight_out: Path, vehicle_path: Path, window_s: tuple[float, float] = (10.0, 40.0),
                      lags: tuple[int, ...] = (4, 5, 6), max_out_delay_frames: int = 60,
                      density_ratio: float | None = None, inputs: AcInputs | None = None) -> AcReplayResult:
    """Replay one ArduCopter firmware flight's folder through the emulator's ArduCopter loops;
    compare over ``window_s`` of mission time. ``density_ratio``: the air density ratio the
    mixer compensates (default: ISA at the log's barometer altitude, SITL's home 584 m: 0.945).
    ``inputs``: the flight's :func:`ac_inputs`, if already read (then ``density_ratio`` is theirs)."""
    inp = inputs if inputs is not None else ac_inputs(flight_out, vehicle_path, density_ratio)
    store, used, g, A, factors, tmax, facts = (inp.store, inp.params_from_log, inp.gains, inp.allocation,
                                               inp.factors, inp.tmax_n, inp.facts)
    t_ap, tm, sp, thr = inp.setpoints
    T, w, quat, tq_real = inp.T, inp.w, inp.quat, inp.tq_real
    est = facts["att"]
    # the firmware's attitude target relative to its estimate, at each ATT record: the replay's
    # target is put back there every record (an open-loop replay of an integrating attitude
    # target drifts away from the real one; between records it integrates on its own)
    target_rel = attitude_targets_relative(facts)
    t_start = t_ap[0] - tm[0]
    run = (T >= t_ap[0]) & (T <= t_start + window_s[1])
    Tr, wr, qr, real = T[run], w[run], quat[run], tq_real[run]
    frame_s = float(np.median(np.diff(Tr)))
    cmp_ = Tr >= t_start + window_s[0]
    if cmp_.sum() < 100:
        raise ConformanceError(f"{flight_out}: fewer than 100 truth frames in the window {window_s}")
    loop_s = 1.0 / g.loop_hz
    best = None
    for lag in lags:
        j = np.clip(np.searchsorted(t_ap, Tr - lag * frame_s, side="right") - 1, 0, len(t_ap) - 1)
        mem, out, held = _start_memory(facts, Tr[0]), np.empty_like(real), np.zeros(3)
        mix_ratio, next_t = 0.5, Tr[0]
        n_att = int(np.searchsorted(est[:, 0], Tr[0]))
        for k in range(len(Tr)):
            gyro, mem = att.gyro_filter(wr[k], g, mem, 1.0 / frame_s)  # the IMU at the physics rate
            if Tr[k] >= next_t - 1e-9:
                next_t += loop_s
                if n_att < len(est) and Tr[k] >= est[n_att, 0]:
                    mem = _with_target(mem, att.q_mul(qr[k], target_rel[n_att]))
                    while n_att < len(est) and Tr[k] >= est[n_att, 0]:
                        n_att += 1
                rate_tgt, _, sc, mem = att.input_rate_bf(sp[j[k]], qr[k], gyro, g, mem, loop_s)
                rpy, mem = att.rate_pids(rate_tgt, gyro, g, mem, loop_s, sc)
                throttle = att.boosted_throttle(float(thr[j[k]]), qr[k])
                avg_max = att.throttle_avg_max(throttle, mix_ratio, store["MOT_THST_HOVER"])
                frac, limit = att.mix(rpy, throttle, factors, g, avg_max)
                mem = _with_limit(mem, limit)
                held = A[1:4] @ (att.rotor_thrust_fraction(att.thrust_to_actuator(frac, g)) * tmax)
            out[k] = held
        idx = np.nonzero(cmp_)[0]
        for shift in range(max_out_delay_frames + 1):
            # the output computed at frame k reaches the plant at frame k + shift
            k_out = idx[idx + shift < len(Tr)]
            e, r = out[k_out], real[k_out + shift]
            rms = np.sqrt(np.mean(r ** 2, axis=0))
            rel = np.sqrt(np.mean((e - r) ** 2, axis=0)) / np.maximum(rms, 1e-9)
            gain = np.sum(e * r, axis=0) / np.maximum(np.sum(e * e, axis=0), 1e-12)
            score = float(rel[:2].sum())
            if best is None or score < best[0]:
                best = (score, AcReplayResult(rel, gain, rms, lag, frame_s, window_s, used, shift,
                                              series=(Tr[k_out + shift], e, r)))
    res = best[1]
    rel_low, gain_low = _lowpass_compare(res.series[1], res.series[2], 1.0 / frame_s)
    return replace(res, rel_rms_error_below_5hz=rel_low, gain_below_5hz=gain_low)


def _lowpass_compare(e: np.ndarray, r: np.ndarray, fs_hz: float, fc_hz: float = 5.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(relative RMS error against the real torque's full RMS, gain real / emulated) of both
    torques (n, 3) low-passed at ``fc_hz`` (second-order Butterworth, forward and back)."""
    from scipy.signal import butter, filtfilt

    b, a = butter(2, fc_hz / (0.5 * fs_hz))
    el, rl = filtfilt(b, a, e, axis=0), filtfilt(b, a, r, axis=0)
    rel = np.sqrt(np.mean((el - rl) ** 2, axis=0)) / np.maximum(np.sqrt(np.mean(r ** 2, axis=0)), 1e-9)
    return rel, np.sum(el * rl, axis=0) / np.maximum(np.sum(el * el, axis=0), 1e-12)


def _start_memory(facts: dict, t0: float) -> att.AcMemory:
    """The firmware's integrators at the replay's start (its PID records, the first at or after
    ``t0``): they hold what it had learned of the arm's and the frame's steady torque."""
    mem = att.ac_memory()
    i0 = np.zeros(3)
    for a, kind in enumerate(("PIDR", "PIDP", "PIDY")):
        rows = facts["pid_i"].get(kind)
        if rows is not None and len(rows):
            i0[a] = rows[min(int(np.searchsorted(rows[:, 0], t0)), len(rows) - 1), 1]
    return replace(mem, pid=replace(mem.pid, integrator=i0))


def _with_limit(mem: att.AcMemory, limit: np.ndarray) -> att.AcMemory:
    return replace(mem, limit=limit)


def _with_target(mem: att.AcMemory, target: np.ndarray) -> att.AcMemory:
    return replace(mem, att_target=target)


__all__ = ["AcInputs", "AcReplayResult", "ac_inputs", "firmware_log_values", "isa_density_ratio",
           "replay_arducopter"]
