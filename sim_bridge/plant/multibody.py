"""Truth multibody dynamics of UAV + arm on a floating base (Pinocchio).

The truth plant builds its **own** Pinocchio model from a vehicle description: it shares no
model object and no kinematics code with ``companion.model`` (the DH transform is written out
again here on purpose, so an error in one is not silently cancelled by the same error in the
other). A payload held by the gripper is a point mass on link 4 that only the plant knows of.

Generalised coordinates (Pinocchio free-flyer convention):
``q = [p_ned (3), quat_xyzw body->NED (4), q_arm (n)]``,
``v = [v_frd (3), w_frd (3), dq_arm (n)]`` (base velocities in body axes).

Integration: semi-implicit (symplectic) Euler at a fixed step, ``v+ = v + a(q, v) dt`` then
``q+ = q (+) v+ dt`` on the SE(3) x R^n manifold (``pin.integrate``). Why not RK4: the
dynamics are smooth at the 1 ms step (fastest mode: the 30 ms motor lag, handled exactly by
its own discretisation in :mod:`sim_bridge.plant.rotors`), one dynamics evaluation per step
keeps the simulation well above 20x real time, and symplectic Euler does not drain or pump
energy from the undamped rigid-body modes the way explicit Euler does. The tests bound the
integration error against closed-form free flight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from aerial_common.linalg import cross3, solve3
from aerial_common.vehicle import VehicleConfig

#: Tool-centre point on link 4 (ROBOTIS URDF: end-effector 0.126 m along link 4's x axis).
TOOL_POINT_LINK4_M = np.array([0.126, 0.0, 0.0])


def _dh_placement(alpha_prev: float, a_prev: float, d: float, offset: float) -> pin.SE3:
    """``Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(offset) Trans_z(d)`` as a 4x4 product."""
    ca, sa = np.cos(alpha_prev), np.sin(alpha_prev)
    co, so = np.cos(offset), np.sin(offset)
    Rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1.0]])
    Tx = np.eye(4)
    Tx[0, 3] = a_prev
    Rz = np.array([[co, -so, 0, 0], [so, co, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    Tz = np.eye(4)
    Tz[2, 3] = d
    T = Rx @ Tx @ Rz @ Tz
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


@dataclass(frozen=True, eq=False)
class TruthModel:
    """The plant's Pinocchio model (free flyer + arm) for one payload mass."""

    model: pin.Model
    data: pin.Data  # scratch buffer, no state between calls
    n_joints: int
    arm_joint_ids: tuple[int, ...]
    payload_kg: float
    mass_total_kg: float
    uav_mass_kg: float
    uav_inertia_kgm2: np.ndarray  # (3, 3) about o (the frame's centroid's inertia moved to o)
    gravity_m_s2: float
    uav_cog_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the frame's centroid from o

    @property
    def uav_inertia_rows(self) -> tuple[tuple[float, float, float], ...]:
        """The UAV body's inertia (kg m^2, FRD at o) as nested float tuples, for scalar code."""
        rows = self.__dict__.get("_rows")
        if rows is None:  # cached on the frozen instance: built once per model
            rows = tuple(tuple(r) for r in self.uav_inertia_kgm2.tolist())
            self.__dict__["_rows"] = rows
        return rows


def build_truth_model(
    vehicle: VehicleConfig, payload_kg: float = 0.0, armature_kgm2: float = 0.0,
    uav_cog_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> TruthModel:
    """Free-flyer UAV + arm; gravity +z (NED). ``armature_kgm2`` is the reflected rotor
    inertia of each joint's gearmotor (0 when joints are prescribed: it does not matter then).
    ``uav_cog_frd_m``: the frame's centroid from o (a built vehicle's; the file puts it at o),
    its inertia then taken about that centroid."""
    m = pin.Model()
    m.name = f"{vehicle.name}_truth"
    m.gravity = pin.Motion(np.array([0.0, 0.0, vehicle.gravity_m_s2]), np.zeros(3))
    root = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "uav")
    m.appendBodyToJoint(
        root,
        pin.Inertia(vehicle.uav.mass_kg, np.asarray(uav_cog_frd_m, dtype=float), np.asarray(vehicle.uav.inertia_frd_kgm2)),
        pin.SE3.Identity(),
    )
    parent = root
    ids = []
    for i, (row, link) in enumerate(zip(vehicle.arm.dh, vehicle.arm.links, strict=True)):
        place = _dh_placement(row.alpha_prev_rad, row.a_prev_m, row.d_m, row.theta_offset_rad)
        jid = m.addJoint(parent, pin.JointModelRZ(), place, f"arm_joint{i + 1}")
        m.appendBodyToJoint(
            jid,
            pin.Inertia(link.mass_kg, np.asarray(link.com_link_m), np.asarray(link.inertia_com_link_kgm2)),
            pin.SE3.Identity(),
        )
        ids.append(jid)
        parent = jid
    if payload_kg < 0.0:
        raise ValueError(f"payload_kg must be >= 0, got {payload_kg}")
    if payload_kg > 0.0:
        m.appendBodyToJoint(
            ids[-1], pin.Inertia(payload_kg, TOOL_POINT_LINK4_M, np.zeros((3, 3))), pin.SE3.Identity()
        )
    n = len(ids)
    m.armature[6:] = armature_kgm2
    total = vehicle.uav.mass_kg + sum(lk.mass_kg for lk in vehicle.arm.links) + payload_kg
    c = np.asarray(uav_cog_frd_m, dtype=float)
    J_o = np.asarray(vehicle.uav.inertia_frd_kgm2) + vehicle.uav.mass_kg * (c @ c * np.eye(3) - np.outer(c, c))
    return TruthModel(m, m.createData(), n, tuple(ids), float(payload_kg), float(total),
                      float(vehicle.uav.mass_kg), J_o, float(vehicle.gravity_m_s2),
                      (float(c[0]), float(c[1]), float(c[2])))


@dataclass(frozen=True, eq=False)
class RigidState:
    """Floating-base state, held as Pinocchio's (q, v) so a step converts nothing; read it
    through the named properties. Shapes in brackets.

    pos_ned_m [3]: position of o; quat_wxyz [4]: body FRD -> NED, scalar first;
    vel_frd_m_s [3]: velocity of o in body axes; rates_frd_rad_s [3]: body angular velocity;
    q_rad, dq_rad_s [n]: arm joints (DH theta_i).
    """

    q_pin: np.ndarray  # [p_ned (3), quat xyzw (4), q_arm (n)]
    v_pin: np.ndarray  # [v_frd (3), w_frd (3), dq_arm (n)]

    @staticmethod
    def make(pos_ned_m, quat_wxyz, vel_frd_m_s, rates_frd_rad_s, q_rad, dq_rad_s) -> RigidState:
        w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
        q = np.concatenate((np.asarray(pos_ned_m, dtype=float), (x, y, z, w), np.asarray(q_rad, dtype=float)))
        v = np.concatenate((np.asarray(vel_frd_m_s, dtype=float), np.asarray(rates_frd_rad_s, dtype=float),
                            np.asarray(dq_rad_s, dtype=float)))
        return RigidState(q, v)

    def with_joints(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> RigidState:
        q, v = self.q_pin.copy(), self.v_pin.copy()
        q[7:] = q_rad
        v[6:] = dq_rad_s
        return RigidState(q, v)

    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.q_pin[:3]

    @property
    def quat_wxyz(self) -> np.ndarray:
        x, y, z, w = self.q_pin[3:7]
        return np.array((w, x, y, z))

    @property
    def vel_frd_m_s(self) -> np.ndarray:
        return self.v_pin[:3]

    @property
    def rates_frd_rad_s(self) -> np.ndarray:
        return self.v_pin[3:6]

    @property
    def q_rad(self) -> np.ndarray:
        return self.q_pin[7:]

    @property
    def dq_rad_s(self) -> np.ndarray:
        return self.v_pin[6:]

    @property
    def R_frd2ned(self) -> np.ndarray:
        x, y, z, w = self.q_pin[3:7].tolist()
        return np.array((
            (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        ))

    def pin_q(self) -> np.ndarray:
        return self.q_pin

    def pin_v(self) -> np.ndarray:
        return self.v_pin


@dataclass(frozen=True, eq=False)
class Accelerations:
    """Result of one dynamics evaluation; the vectors are built when read (most steps read
    none of them: sensors and logs sample a fraction of the plant's steps).

    acc_frd_m_s2 [3]: inertial acceleration of o, body axes (what an ideal accelerometer plus
    gravity sees); ang_acc_frd_rad_s2 [3]; ddq_rad_s2 [n];
    mount_force_frd_n, mount_torque_frd_nm [3]: the wrench the arm exerts on the UAV body at
    the mount, reduced to o, body axes (the paper's force/torque sensor; equal to tau_dis of
    the coupling wrench of docs/model.md for the torque).
    """

    #: (acc_frd_m_s2, ang_acc_frd_rad_s2, mount_force_frd_n, mount_torque_frd_nm), each three floats
    base_floats: tuple[tuple[float, float, float], ...]
    dv: np.ndarray  # Pinocchio acceleration vector (6 + n), kernel use

    @property
    def acc_frd_m_s2(self) -> np.ndarray:
        return np.array(self.base_floats[0])

    @property
    def ang_acc_frd_rad_s2(self) -> np.ndarray:
        return np.array(self.base_floats[1])

    @property
    def ddq_rad_s2(self) -> np.ndarray:
        return self.dv[6:].copy()

    @property
    def mount_force_frd_n(self) -> np.ndarray:
        return np.array(self.base_floats[2])

    @property
    def mount_torque_frd_nm(self) -> np.ndarray:
        return np.array(self.base_floats[3])

    def held_still(self) -> Accelerations:
        """The same with the body's linear and angular acceleration zero (held by the ground)."""
        a, dw, f, t = self.base_floats
        return Accelerations(((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), f, t), self.dv)


def tool_pose_ned(tm: TruthModel, s: RigidState) -> tuple[np.ndarray, np.ndarray]:
    """The arm's tool-centre point: position NED (m) (3,) and link 4's axes -> NED (3, 3)."""
    pin.forwardKinematics(tm.model, tm.data, s.q_pin)
    M = tm.data.oMi[tm.arm_joint_ids[-1]]
    return M.translation + M.rotation @ TOOL_POINT_LINK4_M, M.rotation.copy()


def accelerations(
    tm: TruthModel,
    s: RigidState,
    wrench_body: np.ndarray,
    ddq_prescribed: np.ndarray | None = None,
    tau_joints_nm: np.ndarray | None = None,
) -> Accelerations:
    """Forward dynamics of the base with the joints either prescribed (``ddq_prescribed``,
    hybrid dynamics: the joints' motion is imposed, their torques are whatever it takes) or
    torque-driven (``tau_joints_nm``, full ABA).

    wrench_body [6]: external generalised force on the base at o in body axes,
    ``[force_frd_n, torque_frd_nm]`` (propellers + disturbances).
    """
    model, data = tm.model, tm.data
    q, v = s.pin_q(), s.pin_v()
    if (ddq_prescribed is None) == (tau_joints_nm is None):
        raise ValueError("give exactly one of ddq_prescribed and tau_joints_nm")
    if ddq_prescribed is not None:
        a0 = np.concatenate((np.zeros(6), ddq_prescribed))
        bias = pin.rnea(model, data, q, v, a0)[:6]  # h_b + M_bj ddq
        a_base = _solve_composite(pin.crba(model, data, q), wrench_body - bias)
        dv = np.concatenate((a_base, ddq_prescribed))
    else:
        tau = np.concatenate((wrench_body, tau_joints_nm))
        dv = np.array(pin.aba(model, data, q, v, tau))
    # The rest in plain floats: a dozen 3-vector numpy operations cost more than the ABA
    vx, vy, vz, wx, wy, wz = v[:6].tolist()
    ax, ay, az, dwx, dwy, dwz = dv[:6].tolist()
    fx, fy, fz, tx, ty, tz = wrench_body.tolist()
    ax, ay, az = ax + wy * vz - wz * vy, ay + wz * vx - wx * vz, az + wx * vy - wy * vx
    # Mount wrench from the UAV body alone (one rigid body, centroid c from o, inertia J_o at o):
    # m_b (a_c - g) = F_ext + F_mount with a_c = a_o + dw x c + w x (w x c);
    # J_o dw + w x J_o w + m_b c x (a_o - g) = tau_ext + tau_mount (about o).
    x, y, z, qw = q[3:7].tolist()
    g = tm.gravity_m_s2
    gx, gy, gz = g * 2.0 * (x * z - qw * y), g * 2.0 * (y * z + qw * x), g * (1.0 - 2.0 * (x * x + y * y))
    m = tm.uav_mass_kg
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = tm.uav_inertia_rows
    hx, hy, hz = j00 * wx + j01 * wy + j02 * wz, j10 * wx + j11 * wy + j12 * wz, j20 * wx + j21 * wy + j22 * wz
    force = [m * (ax - gx) - fx, m * (ay - gy) - fy, m * (az - gz) - fz]
    torque = [j00 * dwx + j01 * dwy + j02 * dwz + (wy * hz - wz * hy) - tx,
              j10 * dwx + j11 * dwy + j12 * dwz + (wz * hx - wx * hz) - ty,
              j20 * dwx + j21 * dwy + j22 * dwz + (wx * hy - wy * hx) - tz]
    c = tm.uav_cog_frd_m
    if c != (0.0, 0.0, 0.0):
        lever = np.cross((dwx, dwy, dwz), c) + np.cross((wx, wy, wz), np.cross((wx, wy, wz), c))
        force = [f + m * e for f, e in zip(force, lever.tolist(), strict=True)]
        torque = [t + m * e for t, e in zip(torque, np.cross(c, (ax - gx, ay - gy, az - gz)).tolist(), strict=True)]
    return Accelerations(((ax, ay, az), (dwx, dwy, dwz), tuple(force), tuple(torque)), dv)


def gravity_dir_frd(quat_wxyz: np.ndarray) -> np.ndarray:
    """NED down axis in body axes: third row of R(body -> NED)."""
    return _down_axis_frd(*quat_wxyz.tolist())


def _down_axis_frd(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array((2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def _solve_composite(M: np.ndarray, f6: np.ndarray) -> np.ndarray:
    """Solve ``Y a = f`` for the whole system's composite spatial inertia Y at the base (the
    top-left 6x6 of the CRBA mass matrix, upper triangle filled). With total mass m, centroid
    c and inertia I_c about it: ``alpha = I_c^-1 (tau - c x f)``, ``a = f/m + c x alpha``."""
    rows = M[:6, :6].tolist()  # plain floats: numpy's per-call overhead dominates at 3x3
    m = rows[0][0]
    # Upper block is m [c]x^T: row 0 = m (0, c2, -c1), row 1 = m (-c2, 0, c0).
    c0, c1, c2 = rows[1][5] / m, -rows[0][5] / m, rows[0][4] / m
    c = np.array((c0, c1, c2))
    cc = c0 * c0 + c1 * c1 + c2 * c2
    i00, i01, i02, i11, i12, i22 = (rows[3][3], rows[3][4], rows[3][5], rows[4][4],
                                    rows[4][5], rows[5][5])
    # I_c = I_o - m (|c|^2 1 - c c^T)
    Ic = np.array((
        (i00 - m * (cc - c0 * c0), i01 + m * c0 * c1, i02 + m * c0 * c2),
        (i01 + m * c0 * c1, i11 - m * (cc - c1 * c1), i12 + m * c1 * c2),
        (i02 + m * c0 * c2, i12 + m * c1 * c2, i22 - m * (cc - c2 * c2)),
    ))
    f, tau = f6[:3], f6[3:]
    alpha = solve3(Ic, tau - cross3(c, f))
    return np.concatenate((f / m + cross3(c, alpha), alpha))


def integrate(tm: TruthModel, s: RigidState, dv: np.ndarray, dt: float) -> RigidState:
    """Semi-implicit Euler step on the configuration manifold (pin.integrate keeps the
    quaternion unit)."""
    v_next = s.v_pin + dv * dt
    return RigidState(pin.integrate(tm.model, s.q_pin, v_next * dt), v_next)
