"""The truth plant: ``plant_step(state, inputs, params, dt) -> state``, pure.

Python-control's ``update(t, x, u, params)`` shape: the state is a frozen value, the inputs
are frozen values, ``params`` holds the plant's own Pinocchio models (scratch buffers only) and
its configuration. Nothing here opens a socket or reads a clock; the autopilot emulator and
the scenario runner drive it.

Actuators: ``ideal`` applies the commanded collective thrust and body torque directly (the
paper's simulation); ``rotors`` runs the mixer's speed commands through the first-order motor
lag and the thrust curve. Joints: ``prescribed`` (q, dq, ddq imposed exactly) or ``servo``
(XM430 model of :mod:`sim_bridge.plant.servo` tracking goal positions).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from aerial_common.arm_types import ArmJointState
from aerial_common.frames import R_frd2ned, rotvec_from_R
from aerial_common.vehicle import VehicleConfig
from sim_bridge.plant.disturbances import Disturbances
from sim_bridge.plant.multibody import (
    Accelerations,
    RigidState,
    TruthModel,
    accelerations,
    build_truth_model,
    integrate,
)
from sim_bridge.plant.rotors import RotorGeometry, rotor_geometry, rotor_step
from sim_bridge.plant.servo import ServoParams, servo_torque_on

ACTUATOR_MODES = ("ideal", "rotors")
#: the external force of a step without disturbances: one read-only zero, not one per step
_NO_FORCE_NED_N = np.zeros(3)
_NO_FORCE_NED_N.flags.writeable = False
JOINT_MODES = ("prescribed", "servo")


@dataclass(frozen=True, eq=False)
class WrenchCommand:
    """Ideal actuators: collective thrust (N, along -z body) and body torque (N m, FRD)."""

    thrust_n: float
    torque_frd_nm: np.ndarray


@dataclass(frozen=True, eq=False)
class RotorCommand:
    speed_cmd_rad_s: np.ndarray  # (k,)


@dataclass(frozen=True, eq=False)
class ServoGoals:
    """Goal positions (and velocity feed-forward) for the servos, DH theta_i, written at
    ``issued_t_s``. Between writes the servo moves its internal goal on at ``dq_goal_rad_s``
    (what Dynamixel's velocity profile does with a streamed goal), instead of holding a
    staircase whose 4 ms steps would ring the position loop at the stream rate."""

    q_goal_rad: np.ndarray
    dq_goal_rad_s: np.ndarray
    issued_t_s: float = 0.0
    #: (n,) bool, joints whose servo has torque on (None: all); a servo with torque off (or
    #: shut down by a hardware error) applies no torque and its joint swings freely
    torque_on: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class PlantInputs:
    actuator: WrenchCommand | RotorCommand
    joints: ArmJointState | ServoGoals  # ArmJointState = prescribed motion sampled at t


@dataclass(frozen=True, eq=False)
class PlantState:
    """Truth state at ``t_s`` plus the accelerations of the last step (for ideal sensors and
    the force/torque 'sensor' at the arm mount)."""

    t_s: float
    rigid: RigidState
    rotor_speed_rad_s: np.ndarray  # (k,)
    last: Accelerations | None
    payload_kg: float
    ext_force_ned_n: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def R_frd2ned(self) -> np.ndarray:
        return self.rigid.R_frd2ned

    @property
    def vel_ned_m_s(self) -> np.ndarray:
        return self.R_frd2ned @ self.rigid.vel_frd_m_s


@dataclass(eq=False)
class PlantParams:
    """Configuration and the plant's own models (one per payload mass, built on first use)."""

    vehicle: VehicleConfig
    actuator_mode: str = "ideal"
    joint_mode: str = "prescribed"
    disturbances: Disturbances = field(default_factory=Disturbances)
    servo: ServoParams = field(default_factory=ServoParams)
    #: Flat ground at this NED height (None: no ground, the paper's scenarios start in the
    #: air). Contact is plastic: on touching it the vehicle stops and levels (keeps yaw).
    ground_z_ned_m: float | None = None
    #: a built vehicle's differences from its file (:mod:`.build`): each rotor's k_f and k_m over
    #: the file's (None: all alike), the frame's centroid from o, linear drag per body axis
    rotor_thrust_scale: tuple[float, ...] | None = None
    rotor_torque_scale: tuple[float, ...] | None = None
    uav_cog_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_frd_n_per_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _models: dict = field(default_factory=dict, repr=False, init=False)
    _last: tuple | None = field(default=None, repr=False, init=False)  # (payload_kg, model) of the last step

    def __post_init__(self):
        if self.actuator_mode not in ACTUATOR_MODES:
            raise ValueError(f"actuator_mode must be one of {ACTUATOR_MODES}, got {self.actuator_mode!r}")
        if self.joint_mode not in JOINT_MODES:
            raise ValueError(f"joint_mode must be one of {JOINT_MODES}, got {self.joint_mode!r}")
        self.rotors: RotorGeometry = rotor_geometry(self.vehicle.rotors, self.rotor_thrust_scale,
                                                    self.rotor_torque_scale)

    def model(self, payload_kg: float) -> TruthModel:
        last = self._last
        if last is not None and last[0] == payload_kg:  # the same payload as the step before
            return last[1]
        key = round(payload_kg, 9)
        tm = self._models.get(key)
        if tm is None:
            arm = self.servo.armature_kgm2 if self.joint_mode == "servo" else 0.0
            tm = build_truth_model(self.vehicle, payload_kg=key, armature_kgm2=arm, uav_cog_frd_m=self.uav_cog_frd_m)
            self._models[key] = tm
        self._last = (payload_kg, tm)
        return tm


def initial_state(params: PlantParams, pos_ned_m, yaw_rad: float, q_rad, hover: bool = True) -> PlantState:
    """At rest at ``pos_ned_m`` with the arm at ``q_rad``; rotors spinning at hover speed
    (so the rotor-lag runs start in equilibrium, as the ideal ones do)."""
    half = 0.5 * yaw_rad
    quat = np.array([np.cos(half), 0.0, 0.0, np.sin(half)])
    n = params.vehicle.arm.n_joints
    q = np.asarray(q_rad, dtype=float)
    if q.shape != (n,):
        raise ValueError(f"initial q_rad has shape {q.shape}, the arm has {n} joints")
    rigid = RigidState.make(pos_ned_m, quat, np.zeros(3), np.zeros(3), q, np.zeros(n))
    tm = params.model(0.0)
    k = params.rotors.count
    w_hover = np.sqrt(tm.mass_total_kg * params.vehicle.gravity_m_s2 / k
                      / params.vehicle.rotors.thrust_coeff_n_per_rad2_s2) if hover else 0.0
    return PlantState(0.0, rigid, np.full(k, w_hover), None, 0.0)


def plant_step(state: PlantState, inputs: PlantInputs, params: PlantParams, dt_s: float) -> PlantState:
    """Advance the truth plant by ``dt_s`` (semi-implicit Euler, see :mod:`.multibody`)."""
    t = state.t_s
    dist = params.disturbances
    payload = dist.payload_kg(t)
    tm = params.model(payload)
    s = state.rigid

    act = inputs.actuator
    rotor_speed = state.rotor_speed_rad_s
    if params.actuator_mode == "ideal":
        if not isinstance(act, WrenchCommand):
            raise TypeError("ideal actuators take a WrenchCommand")
        wrench = np.array((0.0, 0.0, -act.thrust_n, *act.torque_frd_nm.tolist()))
    else:
        if not isinstance(act, RotorCommand):
            raise TypeError("rotor actuators take a RotorCommand")
        wrench, rotor_speed = rotor_step(params.rotors, rotor_speed, act.speed_cmd_rad_s, dt_s)

    if params.drag_frd_n_per_m_s != (0.0, 0.0, 0.0):  # airframe and rotor drag, against the body's airspeed
        wrench[:3] -= np.asarray(params.drag_frd_n_per_m_s) * s.vel_frd_m_s
    if dist.steps or dist.gusts:
        R = s.R_frd2ned
        f_ext_ned = dist.force_ned_n(t, R @ s.vel_frd_m_s)
        if f_ext_ned.any():
            wrench[:3] += R.T @ f_ext_ned
    else:
        f_ext_ned = _NO_FORCE_NED_N

    joints = inputs.joints
    if params.joint_mode == "prescribed":
        if not isinstance(joints, ArmJointState):
            raise TypeError("prescribed joints take an ArmJointState")
        # The trajectory's sample at t is imposed (q, dq) and its ddq drives the step; the
        # joints integrate with the base and are re-imposed from the next sample.
        s = s.with_joints(joints.q_rad, joints.dq_rad_s)
        acc = accelerations(tm, s, wrench, ddq_prescribed=joints.ddq_rad_s2)
        nxt = integrate(tm, s, acc.dv, dt_s)
    else:
        if not isinstance(joints, ServoGoals):
            raise TypeError("servo joints take ServoGoals")
        tau_j = servo_torque_on(params.servo, joints.q_goal_rad, joints.dq_goal_rad_s, s.q_rad, s.dq_rad_s,
                                t - joints.issued_t_s, joints.torque_on)
        acc = accelerations(tm, s, wrench, tau_joints_nm=tau_j)
        nxt = integrate(tm, s, acc.dv, dt_s)
    if params.ground_z_ned_m is not None and nxt.q_pin[2] >= params.ground_z_ned_m:
        nxt = _on_ground(nxt, params.ground_z_ned_m)
        # the ground's reaction holds the body still: an accelerometer at rest reads -g, not
        # the free fall the contact-free dynamics computed (the joints keep their motion); a
        # body it tips back to level turns at a rate the gyro sees (_on_ground)
        acc = acc.held_still()
    return PlantState(t + dt_s, nxt, rotor_speed, acc, payload, f_ext_ned)


def on_ground(state: PlantState, params: PlantParams, tol_m: float = 1e-6) -> bool:
    g = params.ground_z_ned_m
    return g is not None and state.rigid.q_pin[2] >= g - tol_m


#: the time constant (s) of the ground's return of a body that tipped on its skids to level:
#: a first-order settle through a body rate the gyro sees. A snap back to level within the step
#: is a rotation no gyro sees: while a vehicle sits light on its skids (an underpowered build at
#: lift-off), every substep that lifts and tips it was undone unseen, and the firmware's
#: attitude estimate walked off (PX4 EKF2: 7.7 mrad of pitch, a -21 mm/s velocity bias)
GROUND_SETTLE_S = 0.02


def _on_ground(s: RigidState, ground_z: float) -> RigidState:
    """``s`` held by flat ground at ``ground_z`` (NED, m): on it, at rest, and turning back to
    level (yaw kept) at ``tilt / GROUND_SETTLE_S``, a body rate (FRD) of the state."""
    q, v = s.q_pin.copy(), s.v_pin.copy()
    x, y, z, w = q[3:7]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    q[2] = ground_z
    v[:3] = 0.0
    # body axes: the rotation from this attitude to level
    v[3:6] = rotvec_from_R(s.R_frd2ned.T @ R_frd2ned((0.0, 0.0, yaw))) / GROUND_SETTLE_S
    return RigidState(q, v)
