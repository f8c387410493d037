"""The arm as the control loop sees it: opened on its bus, driven to the mission's start pose,
one bus cycle per control cycle beside the loop (:mod:`companion.arm_worker`), the gripper, and
the rule that turns failed bus cycles into an arm fault.

A failed cycle (no reply, a bad reply, a tracking error past ``arm_tracking_limit_rad``) is
counted; ``arm_fault_cycles`` in a row, or one hardware error the servo reports itself, freeze
the arm at its last goal (nothing more is sent) and the app drops the coupling feed-forward
(:meth:`companion.supervisor.Supervisor.without_feedforward`). The accounting is the pure
:func:`account`; the I/O is :class:`ArmService`'s.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from aerial_common.measurements import JointMeasurement
from arm_driver.bus import DxlError
from arm_driver.manipulator import ArmFaultError, ArmReading, JointLimitError
from arm_driver.transport import TransportError
from companion.app_config import CompanionConfig
from companion.arm_worker import ArmResult, ArmWorker
from companion.phases import FlightAborted

#: what a bus cycle can fail with; each is a failed cycle, never a crash of the loop
ARM_ERRORS = (DxlError, TransportError, ArmFaultError, JointLimitError)
#: the arm is at the start pose when every joint is this close to it (rad)
START_POSE_TOL_RAD = 0.03
#: autopilot s of streaming the arm has to reach the start pose
START_POSE_TIMEOUT_S = 15.0
#: the servos' hardware-error status is polled at this rate (Hz)
STATUS_POLL_HZ = 5.0
#: joint speed of the stow after a hand-over (rad/s): a slow fold, a small disturbance to the
#: pilot (the mission's own sines peak at 0.3-0.4 rad/s)
STOW_SPEED_RAD_S = 0.5
#: how long past the fold's own time the stow may take to settle (s), and its cycle (s)
STOW_SETTLE_S = 2.0
STOW_STEP_S = 0.02


@dataclass(frozen=True)
class ArmHealth:
    """fails: failed bus cycles in a row; frozen: the arm holds its last goal, nothing is sent;
    last_reading: the newest good joint reading (None before the first)."""

    fails: int = 0
    frozen: bool = False
    last_reading: ArmReading | None = None


def account(health: ArmHealth, results: Sequence[ArmResult], fault_cycles: int) -> tuple[ArmHealth, str | None]:
    """The bus cycles that completed since the last control cycle, oldest first. Returns the
    new health and, when the arm froze in them, why (else None)."""
    for res in results:
        if health.frozen:
            break
        if res.why is None:
            health = replace(health, fails=0, last_reading=res.reading)
            continue
        fails = health.fails + 1
        if fails >= fault_cycles or res.why.startswith(("hardware", "ArmFault")):
            return replace(health, fails=fails, frozen=True), res.why
        health = replace(health, fails=fails)
    return health, None


def joint_measurement(health: ArmHealth, t_s: float, goal_q_rad: np.ndarray, goal_dq_rad_s: np.ndarray,
                      has_arm: bool) -> JointMeasurement:
    """What the coupling model flies on: the newest reading (still joints once frozen: the
    servos hold their goal), or the commanded joints where there is no arm or no reading yet."""
    last = health.last_reading
    if has_arm and last is not None:
        return JointMeasurement(t_s, last.q_rad, np.zeros_like(goal_q_rad) if health.frozen else last.dq_rad_s)
    return JointMeasurement(t_s, goal_q_rad, goal_dq_rad_s)


class ArmService:
    """The arm on its bus, for one flight. ``present`` is False with no arm port: the coupling
    model then uses the commanded joints. ``silent_drill_due(mission_t_s)``: whether the
    ``arm_silent`` fault drill fires now. Events go to ``on_event`` (text)."""

    def __init__(self, cfg: CompanionConfig, clock: Callable[[], float], on_event: Callable[[str], None],
                 silent_drill_due: Callable[[float], bool],
                 vehicle_clock: Callable[[], float | None] | None = None):
        self.cfg, self.clock, self._event, self._silent_drill_due = cfg, clock, on_event, silent_drill_due
        self._vehicle_clock = vehicle_clock  # the bus's second clock (arm_driver.bus.DynamixelBus)
        self.arm = None
        self.worker: ArmWorker | None = None
        self.health = ArmHealth()
        self.ready = True  # at the start pose (no arm: nothing to wait for)
        self._polls = 0
        self._pose_fails = 0
        self._t_pose_said: float | None = None

    @property
    def present(self) -> bool:
        return self.arm is not None

    async def open(self, stack: contextlib.AsyncExitStack) -> None:
        """Open the bus (closed by ``stack``), set the profiles, torque on, start the worker."""
        if not self.cfg.arm_port:
            self._event("no arm port: the coupling model uses the commanded joints")
            return
        from arm_driver.bus import DynamixelBus
        from arm_driver.manipulator import OpenManipulatorX
        from arm_driver.transport import SerialTransport

        tr = await stack.enter_async_context(SerialTransport(self.cfg.arm_port))
        # short timeouts, one retry: a servo that stops answering must not starve the vehicle's loop
        # and a reply is late on the vehicle's clock too: in SITL the servos stop with the simulator
        arm = OpenManipulatorX(DynamixelBus(tr, timeout_s=self.cfg.safety.arm_timeout_s, retries=1,
                                            vehicle_clock=self._vehicle_clock), clock=self.clock)
        await arm.configure_profiles()
        await arm.set_torque(True)
        self._event("arm: profiles set, torque on")
        self.arm, self.ready = arm, False
        # the arm's bus cycles run beside the control loop (companion/arm_worker.py)
        self.worker = await stack.enter_async_context(ArmWorker(self.cycle))

    async def approach_start_pose(self, q0_rad: np.ndarray, t_s: float, t_stream0_s: float,
                                  progress_every_s: float) -> bool:
        """One bus cycle towards the start pose before take-off; sets ``ready`` there. Returns
        False when the cycle failed on the bus (retried next cycle, as in flight). Raises
        :class:`FlightAborted` after ``arm_fault_cycles`` failed cycles in a row, or when the
        pose is not reached in ``START_POSE_TIMEOUT_S``."""
        try:
            await self.arm.command(q0_rad)
            r = await self.arm.read_state()
        except (DxlError, TransportError) as exc:
            self._pose_fails += 1
            if self._pose_fails >= self.cfg.safety.arm_fault_cycles:
                raise FlightAborted(f"arm bus on the way to the start pose, {self._pose_fails} cycles "
                                    f"in a row: {exc}") from exc
            self._event(f"arm bus on the way to the start pose: {exc} (retrying)")
            return False
        self._pose_fails = 0
        self.ready = bool(np.all(np.abs(r.q_rad - q0_rad) < START_POSE_TOL_RAD))
        if self.ready:
            self.health = replace(self.health, last_reading=r)
            self._event(f"arm at start pose {np.round(r.q_rad, 3).tolist()}")
        elif t_s - t_stream0_s > START_POSE_TIMEOUT_S:
            raise FlightAborted(f"arm did not reach the start pose: at {np.round(r.q_rad, 3).tolist()}")
        elif self._t_pose_said is None or t_s - self._t_pose_said >= progress_every_s:
            self._t_pose_said = t_s
            self._event(f"arm going to the start pose {np.round(q0_rad, 3).tolist()}: at "
                        f"{np.round(r.q_rad, 3).tolist()}")
        return True

    async def cycle(self, goal_q_rad: np.ndarray, mission_t_s: float, autopilot_t_s: float
                    ) -> tuple[ArmReading | None, str | None]:
        """One bus cycle: the goal out, the joints in, the status poll at ``STATUS_POLL_HZ``.
        Returns (reading or None, failure reason or None)."""
        try:
            if self._silent_drill_due(mission_t_s):
                raise DxlError("drill: arm bus silent")
            await self.arm.command(goal_q_rad)
            reading = await self.arm.read_state()
        except ARM_ERRORS as exc:
            return None, f"{type(exc).__name__}: {exc}"
        limit = self.cfg.safety.arm_tracking_limit_rad
        err = float(np.max(np.abs(reading.q_rad - goal_q_rad)))
        if err > limit:
            return reading, f"tracking error {err:.2f} rad (limit {limit})"
        self._polls += 1
        if self._polls % max(1, int(self.cfg.control_rate_hz / STATUS_POLL_HZ)) == 0:
            try:
                errs = await self.arm.hardware_error_poll()
            except (DxlError, TransportError) as exc:
                return reading, f"bus error in the status poll: {exc}"  # counted like any failed cycle
            if errs:  # the servo says it is faulted: no point waiting for more cycles
                return reading, "hardware error " + ", ".join(f"ID {i}: {e!r}" for i, e in errs.items())
        return reading, None

    async def step(self, goal_q_rad: np.ndarray, mission_t_s: float, autopilot_t_s: float) -> str | None:
        """This control cycle's goal: posted to the worker (the cycles that completed since the
        last control cycle are accounted; none when the bus is slower than the loop, and the
        reading ages). Returns why the arm froze, when it froze now. A frozen arm gets nothing."""
        if self.arm is None or self.health.frozen:
            return None
        if self.worker is not None:
            self.worker.post(goal_q_rad, mission_t_s, autopilot_t_s)
            results = self.worker.take()
        else:
            reading, why = await self.cycle(goal_q_rad, mission_t_s, autopilot_t_s)
            results = [ArmResult(goal_q_rad, reading, why)]
        self.health, why = account(self.health, results, self.cfg.safety.arm_fault_cycles)
        return why

    async def stow(self, q_rad: np.ndarray, mission_t_s: float, autopilot_time: Callable[[], float]) -> str:
        """Fold the arm to ``q_rad`` (the vehicle was handed over: its pilot should fly a vehicle
        whose arm is still and near its centre): a straight line in joint space at
        ``STOW_SPEED_RAD_S``, posted cycle by cycle as in flight, so the tracking rule holds.
        Returns what happened, for the event log."""
        if self.arm is None or self.health.frozen or self.health.last_reading is None:
            return "arm not stowed: " + ("no arm" if self.arm is None else "frozen" if self.health.frozen
                                         else "no reading yet")
        q_from = np.asarray(self.health.last_reading.q_rad, dtype=float)
        span = float(np.max(np.abs(q_rad - q_from)))
        t_move = span / STOW_SPEED_RAD_S
        t0 = self.clock()
        while True:
            s = min(1.0, (self.clock() - t0) / t_move) if t_move > 0 else 1.0
            why = await self.step(q_from + s * (q_rad - q_from), mission_t_s, autopilot_time())
            if why is not None:
                return f"arm not stowed: {why}"
            r = self.health.last_reading
            if s >= 1.0 and r is not None and np.all(np.abs(r.q_rad - q_rad) < START_POSE_TOL_RAD):
                return f"arm stowed at {np.round(r.q_rad, 3).tolist()} in {self.clock() - t0:.1f} s"
            if self.clock() - t0 > t_move + STOW_SETTLE_S:
                return f"arm not stowed in {t_move + STOW_SETTLE_S:.1f} s: at {np.round(r.q_rad, 3).tolist()}"
            await asyncio.sleep(STOW_STEP_S)

    async def gripper(self, closed: bool) -> str | None:
        """Close or open the gripper (a frozen arm: nothing). Returns the failure, or None."""
        if self.arm is None or self.health.frozen:
            return None
        try:
            await self.arm.gripper(closed)
        except ARM_ERRORS as exc:
            return f"gripper command failed: {exc}"
        return None

    def counters(self) -> dict[str, int]:
        if self.worker is None:
            return {}
        st = self.arm.bus.stats()
        return {"arm_worker_cycles": self.worker.cycles, "arm_results_dropped": self.worker.dropped,
                "arm_bus_timeouts": st.timeouts, "arm_bus_held_while_vehicle_still": st.held_while_vehicle_still}
