"""A built vehicle: the aircraft as the workshop built it, not as its file says.

A build file (``configs/builds/*.yaml``) names the nominal vehicle file the firmware's
parameters and the companion's model are computed from, and says how the aircraft on the
bench differs from it: the frame's mass, inertia and centre of gravity, each rotor's thrust and
drag torque, the motors' speed and lag, the battery's sag over the flight, the airframe's drag,
the arm's link masses and centroids, and a payload nobody declared, grasped during the mission.
Only the plant flies the build; nothing in the companion can read it.

:func:`load_build` validates the file (every error names the file, the key and the line) and
returns a :class:`BuiltVehicle`: the plant's :class:`~aerial_common.vehicle.VehicleConfig` plus
the effects a vehicle file has no place for.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerial_common.vehicle import LinkParams, VehicleConfig, load_vehicle
from aerial_common.yamlio import ConfigError, Reader, load_yaml

_TOP = ("name", "nominal_vehicle", "uav", "rotors", "battery", "drag", "arm", "payload")
_UAV = ("mass_scale", "inertia_scale", "cog_offset_frd_m")
_ROTORS = ("thrust_scale", "torque_scale", "max_speed_scale", "time_constant_s")
_BATTERY = ("speed_sag_per_min",)
_DRAG = ("linear_frd_n_per_m_s",)
_ARM = ("link_mass_scale", "link_com_offset_m")
_PAYLOAD = ("mass_kg", "grasp_at_mission_s")
#: a scale outside this is not a build of the nominal vehicle but another aircraft
SCALE_RANGE = (0.5, 2.0)


@dataclass(frozen=True)
class Payload:
    """A point mass at the tool-centre point from ``grasp_at_mission_s`` of the mission's clock
    (the companion is never told of it)."""

    mass_kg: float
    grasp_at_mission_s: float


@dataclass(frozen=True, eq=False)
class BuiltVehicle:
    """The plant's vehicle and the effects beyond a vehicle file. Shapes: ``k`` rotors in the
    plant's numbering (:mod:`.rotors`), body FRD axes at o."""

    name: str
    source: str
    nominal_vehicle: Path
    vehicle: VehicleConfig  # the nominal file with the build's masses, inertias, motor speed and lag
    rotor_thrust_scale: tuple[float, ...]  # (k,) each rotor's k_f over the file's
    rotor_torque_scale: tuple[float, ...]  # (k,) each rotor's k_m over the file's
    uav_cog_frd_m: tuple[float, float, float]  # the frame's centroid from o
    speed_sag_per_min: float  # the motors' top speed falls by this share per minute of flight
    drag_frd_n_per_m_s: tuple[float, float, float]  # linear airframe + rotor drag per body axis
    payload: Payload | None

    def speed_scale(self, t_s: float) -> float:
        """The motors' top speed at physics time ``t_s`` over the file's (battery sag; the
        voltage a LiPo loses under load, and the speed with it, is close to linear over a
        flight's middle)."""
        return max(0.0, 1.0 - self.speed_sag_per_min * t_s / 60.0)


def _scales(r: Reader, kp: tuple, n: int) -> tuple[float, ...]:
    r.sequence(kp, length=n)
    lo, hi = SCALE_RANGE
    return tuple(r.number(kp + (i,), minimum=lo, maximum=hi) for i in range(n))


def _scaled_inertia(J: np.ndarray, s: tuple[float, float, float]) -> np.ndarray:
    """``D J D`` with ``D = diag(sqrt(s))``: each axis' moment times its scale, the products
    scaled so the tensor stays positive definite."""
    d = np.sqrt(np.asarray(s))
    return J * np.outer(d, d)


def _arm(r: Reader, nominal: VehicleConfig) -> tuple[LinkParams, ...]:
    n = nominal.arm.n_joints
    r.unknown_keys(("arm",), _ARM)
    mass = _scales(r, ("arm", "link_mass_scale"), n)
    off = r.array(("arm", "link_com_offset_m"), (n, 3))
    if np.abs(off).max() > 0.05:
        raise r.doc.error(("arm", "link_com_offset_m"), "a link centroid more than 5 cm from the file's is not a build error")
    return tuple(LinkParams(lk.mass_kg * s, np.asarray(lk.com_link_m) + o, np.asarray(lk.inertia_com_link_kgm2) * s)
                 for lk, s, o in zip(nominal.arm.links, mass, off, strict=True))


def _payload(r: Reader) -> Payload | None:
    if not r.has(("payload",)) or r.get(("payload",)) is None:
        return None
    r.unknown_keys(("payload",), _PAYLOAD)
    return Payload(r.number(("payload", "mass_kg"), positive=True, maximum=2.0),
                   r.number(("payload", "grasp_at_mission_s"), nonnegative=True))


def load_build(path: str | Path) -> BuiltVehicle:
    """Read and validate a build file. Raises :class:`ConfigError` naming the key."""
    doc = load_yaml(path)
    if not isinstance(doc.data, dict):
        raise ConfigError(doc.path, "", "expected a mapping at the top level")
    r = Reader(doc)
    r.unknown_keys((), _TOP)
    nominal_path = (Path(doc.path).parent / r.string(("nominal_vehicle",))).resolve()
    if not nominal_path.is_file():
        raise doc.error(("nominal_vehicle",), f"{nominal_path} not found (a path relative to the build file)")
    nominal = load_vehicle(nominal_path)
    k = nominal.rotors.count
    r.unknown_keys(("uav",), _UAV)
    lo, hi = SCALE_RANGE
    mass_scale = r.number(("uav", "mass_scale"), minimum=lo, maximum=hi)
    inertia_scale = _scales(r, ("uav", "inertia_scale"), 3)
    cog = r.array(("uav", "cog_offset_frd_m"), (3,))
    if np.abs(cog).max() > 0.05:
        raise doc.error(("uav", "cog_offset_frd_m"), "a centre of gravity more than 5 cm off is not a build error")
    r.unknown_keys(("rotors",), _ROTORS)
    thrust = _scales(r, ("rotors", "thrust_scale"), k)
    torque = _scales(r, ("rotors", "torque_scale"), k)
    rot = dataclasses.replace(
        nominal.rotors,
        max_speed_rad_s=nominal.rotors.max_speed_rad_s * r.number(("rotors", "max_speed_scale"), minimum=lo, maximum=hi),
        time_constant_s=r.number(("rotors", "time_constant_s"), nonnegative=True, maximum=0.5))
    r.unknown_keys(("battery",), _BATTERY)
    sag = r.number(("battery", "speed_sag_per_min"), nonnegative=True, maximum=0.1)
    r.unknown_keys(("drag",), _DRAG)
    drag = r.array(("drag", "linear_frd_n_per_m_s"), (3,))
    if drag.min() < 0.0:
        raise doc.error(("drag", "linear_frd_n_per_m_s"), f"drag must be >= 0, got {drag.tolist()}")
    uav = dataclasses.replace(nominal.uav, mass_kg=nominal.uav.mass_kg * mass_scale,
                              inertia_frd_kgm2=_scaled_inertia(np.asarray(nominal.uav.inertia_frd_kgm2), inertia_scale))
    arm = dataclasses.replace(nominal.arm, links=_arm(r, nominal))
    name = r.string(("name",))
    vehicle = dataclasses.replace(nominal, name=name, source=doc.path, uav=uav, rotors=rot, arm=arm)
    return BuiltVehicle(name, doc.path, nominal_path, vehicle, thrust, torque,
                        (float(cog[0]), float(cog[1]), float(cog[2])), sag,
                        (float(drag[0]), float(drag[1]), float(drag[2])), _payload(r))


def hover_margin(build: BuiltVehicle, t_s: float = 0.0) -> float:
    """The build's top thrust over its weight with the payload, at ``t_s`` of battery sag: below
    about 1.4 a multirotor has no authority left to hold attitude."""
    v = build.vehicle
    m = v.total_mass_kg + (build.payload.mass_kg if build.payload else 0.0)
    w = v.rotors.max_speed_rad_s * build.speed_scale(t_s)
    t_max = sum(build.rotor_thrust_scale) * v.rotors.thrust_coeff_n_per_rad2_s2 * w * w
    return t_max / (m * v.gravity_m_s2) if m > 0 else math.inf
