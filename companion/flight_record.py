"""What a flight leaves behind, row by row and as a whole: the flight log's columns and the row
builder (one row per control cycle; the Parquet writer is :mod:`companion.flight_log`), and the
flight's summary (``flight.json``: outcome, events, loop timing, counters)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from companion.control.types import Reference
from companion.flight_log import Histogram
from companion.supervisor import Saturation

LOG_COLUMNS = ("t_ap_s", "t_mission_s", "phase", "controller", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
               "roll_rad", "pitch_rad", "yaw_rad", "p_frd_rad_s", "q_frd_rad_s", "r_frd_rad_s", "ref_x_m", "ref_y_m", "ref_z_m",
               "roll_d_rad", "pitch_d_rad", "yaw_d_rad", "thrust_n", "tau_x_nm", "tau_y_nm", "tau_z_nm",
               "thrust_norm", "p_sp_rad_s", "q_sp_rad_s", "r_sp_rad_s", "tau_dis_x_nm", "tau_dis_y_nm",
               "tau_dis_z_nm", "nn_x", "nn_y", "nn_z", "nn_phi", "nn_theta", "nn_psi", "nn_weight_norm", "q1_rad", "q2_rad",
               "q3_rad", "q4_rad", "q1_goal_rad", "q2_goal_rad", "q3_goal_rad", "q4_goal_rad",
               "hover_norm", "saturation", "period_ms", "compute_ms", "tq_gain_x", "tq_gain_y", "tq_gain_z",
               "tq_real_x_nm", "tq_real_y_nm", "tq_real_z_nm", "tau_ask_x_nm", "tau_ask_y_nm", "tau_ask_z_nm",
               "ap_integ_x", "ap_integ_y", "ap_integ_z", "ap_lead_x_rad", "ap_lead_y_rad", "ap_lead_z_rad",
               "tau_exc_x_nm", "tau_exc_y_nm", "tau_exc_z_nm", "t_sent_mono_s")
ZERO3 = (0.0, 0.0, 0.0)
#: (bit, name) of each limit, for the per-limit counts (an enum walk per cycle costs more)
SATURATION_NAMES = tuple((b, b.name.lower()) for b in Saturation if b)


def log_row(meas, tm: float, phase: str, controller: str, ref: Reference, out, thrust_norm: float,
             rates_sp: np.ndarray, q_rad: np.ndarray, goal_q: np.ndarray, hover_norm: float, saturation: int,
             period_ms: float, compute_ms: float, tq_gain=(1.0, 1.0, 1.0), tq_real_nm=(0.0, 0.0, 0.0),
             asked_nm=(0.0, 0.0, 0.0), ap_state=None, excitation_nm=(0.0, 0.0, 0.0),
             t_sent_mono_s: float = float("nan")) -> list:
    """One row of LOG_COLUMNS, in its order. ``out`` None (the autopilot baseline: no controller
    runs): its columns are zero. tq_gain (3,): the torque-path gain applied
    (:mod:`companion.control.torque_id`); tq_real_nm (3,): the torque the motion implied;
    asked_nm (3,): the torque asked of the firmware's rate loop (N m, after torque_scale and the
    identified gain); ap_state: the companion's model of that loop (:class:`RateLoopState`: its
    integrator, normalised, and ArduCopter's attitude-target lead, rad); excitation_nm (3,): the
    mission's torque excitation, part of asked_nm; t_sent_mono_s: the app's clock (CLOCK_MONOTONIC
    in ``companion fly``, the clock every process on the machine shares) when the setpoint went
    to the link, NaN when none was sent: a SITL replay matches it against the simulator's
    stamps to know which setpoint the firmware had at each of its frames."""
    z3 = (0.0, 0.0, 0.0)
    if out is None:
        ctrl = [*z3, 0.0, *z3]
        dis, nn, wn = z3, [0.0] * 6, 0.0
    else:
        ctrl = [*_floats(out.rpy_desired_rad), out.thrust_n, *_floats(out.torque_frd_nm)]
        dis = _floats(out.coupling.torque_frd_nm) if out.coupling is not None else z3
        nn, wn = _floats(out.nn_output), float(np.max(out.nn_weight_norm))
    # vectors as Python floats (ndarray.tolist): the same values, a third of the cost of
    # unpacking numpy scalars here and in the writer's conversion
    return [meas.t_s, tm, phase, controller, *meas.pos_ned_m.tolist(), *meas.vel_ned_m_s.tolist(),
            *meas.rpy_rad.tolist(), *meas.rates_frd_rad_s.tolist(), *_floats(ref.pos_ned_m), *ctrl, thrust_norm,
            *_floats(rates_sp), *dis, *nn, wn, *_floats(q_rad), *_floats(goal_q), hover_norm, saturation, period_ms,
            compute_ms, *_floats(tq_gain), *_floats(tq_real_nm), *_floats(asked_nm),
            *(_floats(ap_state.integ) if ap_state is not None else ZERO3),
            *(_floats(ap_state.angle_err_rad) if ap_state is not None else ZERO3), *_floats(excitation_nm),
            t_sent_mono_s]


def _floats(v) -> list | tuple:
    return v.tolist() if isinstance(v, np.ndarray) else v


@dataclass
class FlightSummary:
    controller: str
    dialect: str
    outcome: str = "not started"
    cycles: int = 0
    stale_cycles: int = 0
    stale_before_flight: int = 0  # state incomplete or old before arming (estimator settling)
    mission_start_ap_s: float | None = None
    mission_end_ap_s: float | None = None
    #: the process's CPU time over the mission's wall time (1.0 = one core busy), all threads
    cpu_share_mission: float | None = None
    #: the autopilot's seconds per wall second over the mission (1.0 flying; a simulator's speed)
    autopilot_clock_rate_mission: float | None = None
    period_ms: Histogram = field(default_factory=Histogram)  # autopilot-time period between cycles
    wall_period_ms: Histogram = field(default_factory=Histogram)  # wall-clock period between cycles
    compute_ms: Histogram = field(default_factory=Histogram)
    events: list = field(default_factory=list)
    #: (autopilot time s, text) of the safety events, for the fault report
    safety_events: list = field(default_factory=list)
    saturated_cycles: int = 0  # cycles with any limit hit
    airborne_mission_s: float | None = None  # mission time the vehicle first left the ground
    forced_disarm: str | None = None  # why the companion disarmed the vehicle itself after LAND
    #: cycles each limit was hit in (a cycle can hit several)
    saturation_cycles: dict = field(default_factory=lambda: {name: 0 for _, name in SATURATION_NAMES})
    stale_episodes: int = 0  # times the state went stale (> link_stale_periods) in the mission
    #: (autopilot time of the last state s, local ms without state when declared stale, the
    #: local deadline ms, the autopilot's clock rate it was counted with), newest 1000
    stale_detections: deque = field(default_factory=lambda: deque(maxlen=1000))
    log_rows: int = 0
    nn_weight_bound_ratio_max: float = 0.0  # max over cycles and channels of |W_c| / bound_c
    #: the rate the loop flew at (Hz): the configured one, or the budget's fallback
    control_rate_hz: float | None = None
    #: each before-arming headroom verdict (companion/headroom.py Headroom.as_dict), in order
    headroom: list = field(default_factory=list)
    counters: dict = field(default_factory=dict)
    torque_id: dict = field(default_factory=dict)  # what the torque-path identification found

    def add_cycle(self, period_ms: float | None, wall_period_ms: float | None = None,
                  compute_ms: float | None = None, saturation: int = 0) -> None:
        """One control cycle: its autopilot-time period (None: the first), its wall-clock period
        and compute time (None: not measured, the baseline logs only) and the limits it hit
        (:class:`companion.supervisor.Saturation` bits)."""
        self.cycles += 1
        if period_ms is not None:
            self.period_ms.add(period_ms)
            if wall_period_ms is not None:
                self.wall_period_ms.add(wall_period_ms)
        if compute_ms is not None:
            self.compute_ms.add(compute_ms)
        if saturation:
            self.saturated_cycles += 1
            for bit, name in SATURATION_NAMES:
                if saturation & bit:
                    self.saturation_cycles[name] += 1

    def as_dict(self) -> dict:
        p, c, w = self.period_ms, self.compute_ms, self.wall_period_ms
        return {"controller": self.controller, "dialect": self.dialect, "outcome": self.outcome,
                "cycles": self.cycles, "stale_cycles": self.stale_cycles,
                "stale_before_flight": self.stale_before_flight, "log_rows": self.log_rows,
                "saturated_cycles": self.saturated_cycles, "airborne_mission_s": self.airborne_mission_s,
                "forced_disarm": self.forced_disarm, "saturation_cycles": dict(self.saturation_cycles),
                "stale_episodes": self.stale_episodes,
                "stale_detections": list(self.stale_detections), "nn_weight_bound_ratio_max": self.nn_weight_bound_ratio_max,
                "mission_start_autopilot_s": self.mission_start_ap_s,
                "mission_end_autopilot_s": self.mission_end_ap_s,
                "cpu_share_mission": self.cpu_share_mission,
                "autopilot_clock_rate_mission": self.autopilot_clock_rate_mission,
                "loop_rate_hz_mean": float(1e3 / p.mean) if p.mean > 0 else None,
                "period_ms_p50": p.percentile(50), "period_ms_p99": p.percentile(99), "period_ms_max": p.max,
                "wall_period_ms_max": w.max,
                "jitter_ms_p99": p.jitter_percentile(99),
                "compute_ms_p50": c.percentile(50), "compute_ms_p99": c.percentile(99),
                "wall_period_ms_p50": w.percentile(50), "wall_period_ms_p99": w.percentile(99),
                "wall_jitter_ms_p99": w.jitter_percentile(99),
                "safety_events": self.safety_events, "counters": self.counters, "torque_id": self.torque_id,
                "events": self.events, "control_rate_hz": self.control_rate_hz, "headroom": self.headroom}


def flight_metadata(cfg, mission, controller: str) -> dict:
    """What the flight log carries about its flight (Parquet key-value metadata): the config,
    vehicle and mission files and their digest, the code's git revision, the start time."""
    import datetime
    import hashlib
    import subprocess
    from pathlib import Path

    from companion.control.rbfnn import RBF_BACKEND
    from companion.model.inertia import VIP_BACKEND

    h = hashlib.sha256()
    for f in sorted({cfg.path, cfg.vehicle.source, mission.path}):
        try:
            h.update(Path(f).read_bytes())
        except OSError:
            h.update(f.encode())
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        rev = "unknown"
    return {"config": cfg.path, "config_sha256": h.hexdigest(), "git_revision": rev,
            "vehicle": cfg.vehicle.name, "controller": controller,
            "dialect": cfg.dialect, "mission": mission.name, "mission_file": mission.path,
            "control_rate_hz": cfg.control_rate_hz, "setpoint_mode": cfg.setpoint_mode,
            "vip_backend": VIP_BACKEND, "rbf_backend": RBF_BACKEND,
            "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}


def flight_json(summary: FlightSummary, link_stats=None, state_rejected: dict | None = None, **extra) -> dict:
    """``flight.json``: the summary, the link's counters (:class:`companion.link.mav.LinkStats`),
    the state assembler's rejects and whatever else the app adds (``extra``, top level)."""
    if link_stats is not None:
        st = link_stats
        summary.counters["mavlink"] = {"received": st.received, "bad_data": st.bad_data, "foreign": st.foreign,
                                       "signing_rejects": st.signing_rejects, "lost": st.lost, "skipped": st.skipped, "sent": st.sent,
                                       "retries": st.retries, "timesync_answered": st.timesync_answered}
    if state_rejected is not None:
        summary.counters["state_rejected"] = dict(state_rejected)
    meta = summary.as_dict()
    meta.update(extra)
    return meta
