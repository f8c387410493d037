"""The companion's safety layer, pure: which controller flies, what a setpoint may be.

* :class:`Supervisor.step` runs the active controller and checks every number it produced
  (outputs and memory: thrust, torque, desired attitude and rates, NN outputs and weights). A
  NaN or Inf anywhere switches to the fallback controller (PID, no network) from a fresh
  memory *in the same cycle*, so no setpoint is ever computed from a poisoned state, and says
  so in the returned events. A fallback that also fails raises :class:`ControllerFault`.
* :meth:`Supervisor.switch` changes the active controller for a reason (the arm bus failed:
  fly without the coupling feed-forward); ANNB -> ANNB keeps the learned weights.
* :func:`saturate_rates` / :func:`saturate_attitude` bound every setpoint by configuration:
  normalised thrust in its range, body rates per axis, and tilt - past ``max_tilt_rad`` the
  roll and pitch rates are replaced by a levelling command.

Memories are frozen values returned by each call (python-control's ``update`` contract);
nothing here does I/O or reads a clock.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from aerial_common.frames import quat_wxyz_from_rpy, rpy_from_quat_wxyz, tilt_rad
from companion.control.annb import AnnbMemory
from companion.control.controller import Controller, Memory
from companion.control.types import ControllerFault, ControlOutput, Reference, VehicleState

ON_ARM_FAULT = ("continue", "land")
#: what the arm does once the vehicle is handed over (the pilot, a failsafe): hold its last goal,
#: or fold back to the mission's start pose (stow) at its profile's speed
ON_HAND_OVER = ("hold", "stow")
LEVELLING_GAIN_1_S = 4.0  # rad/s of roll / pitch rate per rad of angle: a 0.25 s levelling


@dataclass(frozen=True)
class SafetyConfig:
    """``safety:`` of the companion config; every field is required there."""

    link_stale_periods: int  # control periods without fresh state: stop sending setpoints
    link_lost_s: float  # stale this long: give up control for the rest of the flight
    arm_fault_cycles: int  # consecutive failed arm cycles (bus errors, tracking) = arm fault
    arm_tracking_limit_rad: float  # |q - q_goal| beyond this counts as a failed cycle
    arm_timeout_s: float  # one Dynamixel transaction's reply timeout
    on_arm_fault: str  # "continue" (hover on) | "land"
    #: controller -> its twin without coupling feed-forward, flown once the arm is frozen (its
    #: joint readings are gone; feeding forward a stale arm is worse than not)
    arm_fault_controllers: dict[str, str]
    fallback_controller: str  # after a NaN / Inf in the controller
    max_tilt_rad: float
    max_rates_frd_rad_s: tuple[float, float, float]
    thrust_norm_min: float
    thrust_norm_max: float
    signing_key_file: str | None  # MAVLink 2 signing key (0600 file); None: unsigned link
    on_hand_over: str = "hold"  # ON_HAND_OVER: the arm once the vehicle is no longer the companion's

    def __post_init__(self):
        if self.on_hand_over not in ON_HAND_OVER:
            raise ValueError(f"on_hand_over must be one of {ON_HAND_OVER}, got {self.on_hand_over!r}")
        if self.on_arm_fault not in ON_ARM_FAULT:
            raise ValueError(f"on_arm_fault must be one of {ON_ARM_FAULT}, got {self.on_arm_fault!r}")
        if not 0.0 <= self.thrust_norm_min < self.thrust_norm_max <= 1.0:
            raise ValueError("need 0 <= thrust_norm_min < thrust_norm_max <= 1")


@dataclass(frozen=True, eq=False)
class SupervisedMemory:
    active: str
    mem: Memory


def _finite_output(out: ControlOutput) -> str | None:
    """Name of the first non-finite field, or None. Sums are a cheap any-NaN test: NaN and Inf
    propagate through a sum (an Inf - Inf pair gives NaN, also caught)."""
    if not math.isfinite(out.thrust_n):
        return "thrust"
    for name in ("torque_frd_nm", "rpy_desired_rad", "rates_desired_frd_rad_s", "nn_output"):
        if not math.isfinite(sum(getattr(out, name).tolist())):  # a few floats: no numpy reduction
            return name
    return None


def _finite_memory(mem: Memory) -> str | None:
    if isinstance(mem, AnnbMemory):
        if not math.isfinite(float(mem.W.sum())):
            return "NN weights"
        if not math.isfinite(sum(mem.att_c.tolist()) + sum(mem.datt_c.tolist())):
            return "command filter"
        return None
    for name in ("i_vel", "i_rate", "dvel_f", "drate_f"):
        if not math.isfinite(sum(np.ravel(getattr(mem, name)).tolist())):
            return f"PID {name}"
    return None


@dataclass(frozen=True, eq=False)
class Supervisor:
    controllers: dict[str, Controller]
    safety: SafetyConfig

    def __post_init__(self):
        fb = self.safety.fallback_controller
        if fb not in self.controllers:
            raise ValueError(f"safety.fallback_controller {fb!r} is not one of the controllers {sorted(self.controllers)}")
        for name, c in self.controllers.items():
            twin = self.safety.arm_fault_controllers.get(name)
            if c.coupling_model not in ("none", "static") and twin is None:
                raise ValueError(f"safety.arm_fault_controllers: controller {name!r} feeds the coupling "
                                 f"forward and has no twin without it")
            if twin is not None and (twin not in self.controllers
                                     or self.controllers[twin].coupling_model not in ("none", "static")):
                raise ValueError(f"safety.arm_fault_controllers: {name!r} -> {twin!r} must name a controller "
                                 f"with coupling_model none or static")
        if self.controllers[self.safety.fallback_controller].kind != "pid":
            raise ValueError("safety.fallback_controller must be a PID controller (no network to diverge)")

    def initial(self, name: str) -> SupervisedMemory:
        return SupervisedMemory(name, self.controllers[name].initial_memory())

    def without_feedforward(self, smem: SupervisedMemory) -> SupervisedMemory:
        """The active controller's twin without coupling feed-forward (itself if it has none)."""
        return self.switch(smem, self.safety.arm_fault_controllers.get(smem.active, smem.active))

    def switch(self, smem: SupervisedMemory, name: str) -> SupervisedMemory:
        if name == smem.active:
            return smem
        new, old = self.controllers[name], self.controllers[smem.active]
        a, b = getattr(new.params, "layout", None), getattr(old.params, "layout", None)
        if (new.kind == old.kind == "annb" and a.width == b.width and a.centres.shape == b.centres.shape
                and np.array_equal(a.centres, b.centres)):
            return SupervisedMemory(name, smem.mem)  # the network keeps what it learned
        return SupervisedMemory(name, new.initial_memory())

    def step(self, state: VehicleState, ref: Reference, smem: SupervisedMemory, dt_s: float
             ) -> tuple[ControlOutput, SupervisedMemory, list[str]]:
        events: list[str] = []
        bad = _finite_memory(smem.mem)
        if bad is None:
            out, mem, bad = self._checked(smem.active, state, ref, smem.mem, dt_s)
            if bad is None:
                return out, SupervisedMemory(smem.active, mem), events
        fb = self.safety.fallback_controller
        if smem.active == fb:
            raise ControllerFault(f"{bad} in the fallback controller {fb!r}")
        events.append(f"controller fault: {bad} in {smem.active!r}; falling back to {fb!r}")
        out, mem, bad = self._checked(fb, state, ref, self.initial(fb).mem, dt_s)
        if bad is not None:
            raise ControllerFault(f"{bad} in the fallback controller {fb!r}")
        return out, SupervisedMemory(fb, mem), events

    def _checked(self, name: str, state, ref, mem, dt_s):
        """(output, memory, None) or (None, None, what went wrong)."""
        try:
            out, new = self.controllers[name].step(state, ref, mem, dt_s)
        except (ValueError, ArithmeticError, ControllerFault) as exc:  # the controllers' own checks
            return None, None, f"{type(exc).__name__} ({exc})"
        bad = _finite_output(out) or _finite_memory(new)
        return (out, new, None) if bad is None else (None, None, f"non-finite {bad}")


class Saturation(enum.IntFlag):
    """Which limits a setpoint hit; logged per cycle as the ``saturation`` column's bits."""

    NONE = 0
    ROLL_RATE = 1
    PITCH_RATE = 2
    YAW_RATE = 4
    TILT = 8  # rates: levelling took over roll / pitch; attitude: the tilt was scaled back
    THRUST_LOW = 16
    THRUST_HIGH = 32


_RATE_BIT_VALUES = (Saturation.ROLL_RATE.value, Saturation.PITCH_RATE.value, Saturation.YAW_RATE.value)


def _thrust_limited(thrust_norm: float, s: SafetyConfig) -> tuple[float, Saturation]:
    if thrust_norm < s.thrust_norm_min:
        return s.thrust_norm_min, Saturation.THRUST_LOW
    if thrust_norm > s.thrust_norm_max:
        return s.thrust_norm_max, Saturation.THRUST_HIGH
    return thrust_norm, Saturation.NONE


def saturate_rates(rates_sp: np.ndarray, thrust_norm: float, rpy_rad: np.ndarray, s: SafetyConfig
                   ) -> tuple[np.ndarray, float, Saturation]:
    """Body rates (3,) FRD rad/s + normalised thrust within the limits; returns (rates, thrust,
    the limits hit)."""
    # on Python floats, the bits as an int, one flag built at the end: numpy scalar indexing and
    # flag arithmetic were most of this function's cost, once a cycle
    r = np.asarray(rates_sp, dtype=float).tolist()
    sat = 0
    if tilt_rad(rpy_rad) > s.max_tilt_rad:
        # past the envelope the controller's roll and pitch rates are not trusted: level
        r[0], r[1] = -LEVELLING_GAIN_1_S * float(rpy_rad[0]), -LEVELLING_GAIN_1_S * float(rpy_rad[1])
        sat |= Saturation.TILT.value
    for i, bit in enumerate(_RATE_BIT_VALUES):
        lim = s.max_rates_frd_rad_s[i]
        if abs(r[i]) > lim:
            r[i] = math.copysign(lim, r[i])
            sat |= bit
    t, t_sat = _thrust_limited(thrust_norm, s)
    return np.array(r), t, Saturation(sat) | t_sat


def saturate_attitude(q_sp_wxyz: np.ndarray, thrust_norm: float, s: SafetyConfig
                      ) -> tuple[np.ndarray, float, Saturation]:
    """Attitude + normalised thrust within the limits: a tilt beyond ``max_tilt_rad`` is scaled
    back to about the limit (roll and pitch scaled alike, heading kept)."""
    rpy = rpy_from_quat_wxyz(q_sp_wxyz)
    tilt = tilt_rad(rpy)
    sat = Saturation.NONE
    q = np.asarray(q_sp_wxyz, dtype=float)
    if tilt > s.max_tilt_rad:
        k = s.max_tilt_rad / tilt
        q = quat_wxyz_from_rpy(np.array([rpy[0] * k, rpy[1] * k, rpy[2]]))
        sat = Saturation.TILT
    t, t_sat = _thrust_limited(thrust_norm, s)
    return q, t, sat | t_sat
