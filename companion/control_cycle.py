"""One control cycle of the companion as a pure function: state in, setpoint out.

``control_cycle(inputs, supervisor, memory, params) -> (CycleResult, CycleMemory)`` is what
``companion fly`` runs at its control rate between reading the autopilot's state and sending the
setpoint. It estimates (joint and vehicle state), runs the supervised controller (ANNB / PID /
PID_ff with its fallbacks), learns the hover thrust and the torque path's gain, maps torque to
the firmware's rate (or attitude) setpoint through the companion's model of the firmware's rate
loop, and saturates the result. Nothing in it does I/O, reads a clock or mutates its arguments:
every state it carries from one cycle to the next is in :class:`CycleMemory`, returned anew.
The caller (``companion/app.py``) reads the link and the arm, decides the mission phase, sends
the setpoint and writes the log row.

Shapes and units: positions NED m, rates FRD rad/s, torques FRD N m, thrust normalised 0..1
(``thrust_norm``) or N (``thrust_n``); quaternions scalar first, body -> NED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from aerial_common.frames import quat_wxyz_from_rpy, tilt_rad
from aerial_common.measurements import JointMeasurement, VehicleMeasurement
from companion.app_config import CompanionConfig
from companion.control.setpoint import (
    HoverThrustEstimate,
    RateLoopModel,
    RateLoopState,
    attitude_for_rates,
)
from companion.control.torque_id import TorqueIdMemory, realised_torque_nm, torque_id_step
from companion.control.types import ControllerFault, ControlOutput, Reference
from companion.estimation.estimator import EstimatorMemory, estimate
from companion.supervisor import SupervisedMemory, Supervisor, saturate_attitude, saturate_rates

ZERO3 = np.zeros(3)
ZERO3.setflags(write=False)


#: how far (m) the reference must be above a vehicle on the ground before the vertical channel
#: learns there: a few estimate-noise sigmas, so a vehicle sitting at its start does not wind up
CLIMB_LEARN_MARGIN_M = 0.02


@dataclass(frozen=True, eq=False)
class CycleMemory:
    """What one cycle hands the next: the estimator's, the supervised controller's, the hover
    thrust's, the torque-path identification's and the firmware rate-loop model's memories."""

    estimator: EstimatorMemory
    supervised: SupervisedMemory
    hover: HoverThrustEstimate
    torque_id: TorqueIdMemory
    rate_loop: RateLoopState


@dataclass(frozen=True, eq=False)
class CycleParams:
    """Fixed for a flight: the companion's config, its model of the firmware's rate loop, the
    firmware's attitude P gains (ArduCopter, for the attitude setpoint path; None on PX4), the
    companion's model mass without payload (kg) and gravity (m/s^2)."""

    cfg: CompanionConfig
    rate_model: RateLoopModel
    attitude_p: np.ndarray | None
    model_mass_kg: float
    gravity_m_s2: float


@dataclass(frozen=True, eq=False)
class CycleInputs:
    """This cycle's inputs. ``dt_s``: time since the last cycle (autopilot clock, clamped by the
    caller); ``airborne``: the companion's take-off test passed (integrators and learning run);
    ``learn_hover``: airborne and settled, the hover-thrust estimate may learn;
    ``firmware_integrates``: the firmware's own rate integrators run now (its land detector);
    ``payload_kg``: the declared payload the controller's model carries; ``excitation_frd_nm``:
    the mission's torque excitation, asked of the firmware on top; ``attitude_target_lead_rad``:
    ArduCopter's attitude-target lead over the vehicle as the firmware reports it (None: keep the
    model's)."""

    meas: VehicleMeasurement
    joints: JointMeasurement
    ref: Reference
    dt_s: float
    airborne: bool
    learn_hover: bool
    firmware_integrates: bool
    payload_kg: float = 0.0
    excitation_frd_nm: np.ndarray | None = None  # None: no excitation
    attitude_target_lead_rad: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class CycleResult:
    """The setpoint and what was computed on the way. ``mode``: ``"rates"`` (body rates +
    thrust) or ``"attitude"`` (quaternion + thrust, ``q_sp_wxyz``); ``saturation``: the
    supervisor's saturation bits; ``asked_frd_nm``: the torque asked of the firmware's rate loop;
    ``realised_frd_nm``: the torque the last commands realised (the identification's
    measurement; zero before lift-off); ``events``: the supervisor's safety events."""

    mode: str
    rates_sp_frd_rad_s: np.ndarray
    q_sp_wxyz: np.ndarray | None
    thrust_norm: float
    saturation: int
    output: ControlOutput
    asked_frd_nm: np.ndarray
    realised_frd_nm: np.ndarray
    events: tuple[str, ...]
    nn_weight_bound_ratio: float | None


def control_cycle(inp: CycleInputs, supervisor: Supervisor, mem: CycleMemory, p: CycleParams
                  ) -> tuple[CycleResult, CycleMemory]:
    """One cycle (module docstring). Raises :class:`ControllerFault` on a non-finite setpoint."""
    cfg, sf = p.cfg, p.cfg.safety
    vs, emem = estimate(inp.meas, inp.joints, cfg.estimator, mem.estimator, inp.dt_s)
    smem = mem.supervised
    out, smem_next, events = supervisor.step(vs, inp.ref, smem, inp.dt_s)
    if not inp.airborne and smem_next.active == smem.active:
        # on the ground the controllers hold their integrators and learning, but for the
        # vertical channel's once the reference has left the vehicle below it
        climbing = float(inp.ref.pos_ned_m[2]) < float(vs.pos_ned_m[2]) - CLIMB_LEARN_MARGIN_M
        ctrl = supervisor.controllers[smem.active]
        smem_next = SupervisedMemory(smem.active, ctrl.held(smem.mem, smem_next.mem, climbing))
    smem = smem_next
    tilt = tilt_rad(vs.rpy_rad)
    hover = mem.hover
    thrust_norm = hover.normalised(out.thrust_n, p.model_mass_kg + inp.payload_kg, p.gravity_m_s2)
    if inp.learn_hover:
        hover = hover.update(thrust_norm, float(vs.acc_ned_m_s2[2]), tilt, p.gravity_m_s2, inp.dt_s)
    ap_state = mem.rate_loop
    if inp.attitude_target_lead_rad is not None:
        ap_state = RateLoopState(ap_state.integ, inp.attitude_target_lead_rad)
    # the nominal path gives gain x the torque asked (+ offset): ask for what realises it, the
    # share of its torque the active controller asks of the firmware (torque_scale)
    tid_p, tid = cfg.torque_id, mem.torque_id
    asked_nm = tid.torque_to_ask_nm(out.torque_frd_nm) * cfg.torque_scale_for(smem.active)
    # the mission's excitation (system identification): asked of the firmware as it is, a
    # disturbance to the controller, which sees and rejects its effect
    if inp.excitation_frd_nm is not None and inp.excitation_frd_nm.any():
        asked_nm = asked_nm + inp.excitation_frd_nm
    y_nm = ZERO3
    if inp.airborne and tid_p.enabled:
        # what the last commands realised, against what they asked (the network's and the
        # integrators' learning starts at the same moment, for the same reason); the
        # identification learns from exactly this request, its new gain acts next cycle
        J_b = supervisor.controllers[smem.active].model.J_b_kgm2
        y_nm = realised_torque_nm(J_b, out.coupling_inertia_frd_kgm2, vs.rates_frd_rad_s, vs.ang_acc_frd_rad_s2,
                                  out.coupling.torque_frd_nm if out.coupling is not None else None,
                                  out.ang_acc_desired_frd_rad_s2)
        tid = torque_id_step(tid_p, tid, y_nm, asked_nm, inp.dt_s)
    rates_sp, ap_next = p.rate_model.rates_for_torque(vs.rates_frd_rad_s, asked_nm, ap_state, inp.dt_s)
    if inp.firmware_integrates:
        ap_state = ap_next
    if not (math.isfinite(float(rates_sp.sum())) and math.isfinite(thrust_norm)):
        raise ControllerFault("non-finite setpoint after the rate mapping")
    q_sp = None
    if cfg.setpoint_mode == "attitude":
        # the autopilot's own (measured) attitude, as its attitude loop will use it
        q_sp = attitude_for_rates(quat_wxyz_from_rpy(inp.meas.rpy_rad), rates_sp, p.attitude_p)
        q_sp, thrust_norm, sat = saturate_attitude(q_sp, thrust_norm, sf)
    else:
        rates_sp, thrust_norm, sat = saturate_rates(rates_sp, thrust_norm, inp.meas.rpy_rad, sf)
    w_max = getattr(supervisor.controllers[smem.active].params, "w_max", None)
    ratio = float(np.max(out.nn_weight_norm / w_max)) if w_max is not None else None
    result = CycleResult(cfg.setpoint_mode if cfg.setpoint_mode == "attitude" else "rates", rates_sp, q_sp,
                         float(thrust_norm), int(sat), out, asked_nm, y_nm, tuple(events), ratio)
    return result, replace(mem, estimator=emem, supervised=smem, hover=hover, torque_id=tid, rate_loop=ap_state)
