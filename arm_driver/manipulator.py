"""The OpenMANIPULATOR-X on a Dynamixel bus: joint mapping, limits, checks, state, commands.

Joint angles in and out are the DH table's theta_i used by :mod:`companion.model`:
``theta_i = direction_i * (ticks - 2048) * 2 pi / 4096 + zero_offset_i``. The defaults
(direction +1, offset 0) follow the ROBOTIS convention that 2048 ticks is the straight pose
of the DH table; verify the sense of each joint on your airframe before flight (command
+0.1 rad on one joint and compare with the model).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from arm_driver import control_table as CT
from arm_driver.bus import DxlError, DynamixelBus
from arm_driver.protocol import HardwareError


class ArmFaultError(DxlError):
    """A servo reports a hardware error; the arm refuses to move until it is cleared."""


class JointLimitError(ValueError):
    """A commanded joint angle is outside its limits (refused, never clipped)."""


@dataclass(frozen=True)
class ArmConfig:
    joint_ids: tuple[int, ...] = (11, 12, 13, 14)
    gripper_id: int | None = 15
    direction: tuple[int, ...] = (1, 1, 1, 1)
    zero_offset_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    q_min_rad: tuple[float, ...] = (-math.pi, -1.65, -1.65, -1.7)
    q_max_rad: tuple[float, ...] = (math.pi, 1.65, 1.55, 1.97)
    #: ros2_control defaults for OpenMANIPULATOR-X (reference sec. 3)
    profile_velocity: int = 200
    profile_acceleration: int = 50
    expected_operating_mode: int = 3
    max_return_delay_us: int = 0  # the default 500 us costs ~2 ms per 4-servo read
    use_fast_sync_read: bool = True
    #: gripper servo goal, rad from its centre: open, and closed (past the object, so that in
    #: current-based position mode it squeezes at its current limit). Chosen; check yours.
    gripper_open_rad: float = 0.0
    gripper_closed_rad: float = -0.8

    def __post_init__(self):
        n = len(self.joint_ids)
        for name in ("direction", "zero_offset_rad", "q_min_rad", "q_max_rad"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"ArmConfig.{name} needs {n} entries")
        if any(d not in (-1, 1) for d in self.direction):
            raise ValueError("ArmConfig.direction entries must be +1 or -1")


@dataclass(frozen=True)
class ArmReading:
    """One joint-state sample. Angles in DH theta_i; ``stamp_s`` from the injected clock,
    taken when the reply arrived."""

    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    current_a: np.ndarray
    stamp_s: float


@dataclass(frozen=True)
class CheckItem:
    dxl_id: int
    item: str
    ok: bool
    detail: str


@dataclass(frozen=True)
class StartupReport:
    items: tuple[CheckItem, ...]

    @property
    def ok(self) -> bool:
        return all(i.ok for i in self.items)

    def failures(self) -> list[CheckItem]:
        return [i for i in self.items if not i.ok]

    def __str__(self) -> str:
        lines = [f"{'ID':>4} {'check':<18} {'ok':<4} detail"]
        for i in self.items:
            lines.append(f"{i.dxl_id:>4} {i.item:<18} {'yes' if i.ok else 'NO':<4} {i.detail}")
        return "\n".join(lines)


@dataclass
class OpenManipulatorX:
    bus: DynamixelBus
    config: ArmConfig = field(default_factory=ArmConfig)
    clock: Callable[[], float] = time.monotonic

    # --- mapping ---------------------------------------------------------------------------

    def ticks_to_q(self, ticks: Sequence[int]) -> np.ndarray:
        c = self.config
        return np.array([d * CT.ticks_to_rad(t) + z
                         for t, d, z in zip(ticks, c.direction, c.zero_offset_rad)])

    def q_to_ticks(self, q_rad: Sequence[float]) -> list[int]:
        c = self.config
        return [CT.rad_to_ticks((q - z) * d) for q, d, z in zip(q_rad, c.direction, c.zero_offset_rad)]

    @property
    def all_ids(self) -> tuple[int, ...]:
        c = self.config
        return c.joint_ids + ((c.gripper_id,) if c.gripper_id is not None else ())

    # --- checks ----------------------------------------------------------------------------

    async def startup_check(self) -> StartupReport:
        """Ping every ID; check model number, operating mode, return delay, torque state and
        hardware error. Never raises for a servo problem: it reports it."""
        items: list[CheckItem] = []
        for i in self.all_ids:
            try:
                model, fw = await self.bus.ping(i)
            except DxlError as exc:
                items.append(CheckItem(i, "ping", False, str(exc)))
                continue
            items.append(CheckItem(i, "ping", True, f"firmware {fw}"))
            items.append(CheckItem(i, "model_number", model == CT.MODEL_NUMBER_XM430_W350,
                                   f"{model} (expected {CT.MODEL_NUMBER_XM430_W350} XM430-W350)"))
            try:
                block = await self.bus.read(i, 9, 3)  # return delay, drive mode, operating mode
                hw = (await self.bus.read(i, 70, 1))[0]
                torque = (await self.bus.read(i, 64, 1))[0]
            except DxlError as exc:
                items.append(CheckItem(i, "read", False, str(exc)))
                continue
            rdt_us = 2 * block[0]
            items.append(CheckItem(i, "return_delay", rdt_us <= self.config.max_return_delay_us,
                                   f"{rdt_us} us (want <= {self.config.max_return_delay_us} us; "
                                   "set Return Delay Time (9) with torque off)"))
            want_mode = 5 if i == self.config.gripper_id else self.config.expected_operating_mode
            items.append(CheckItem(i, "operating_mode", block[2] == want_mode,
                                   f"{block[2]} (expected {want_mode})"))
            items.append(CheckItem(i, "hardware_error", hw == 0, repr(HardwareError(hw))))
            items.append(CheckItem(i, "torque", True, "on" if torque else "off"))
        return StartupReport(tuple(items))

    async def hardware_errors(self) -> dict[int, HardwareError]:
        out = {}
        for i in self.config.joint_ids:
            hw = (await self.bus.read(i, 70, 1))[0]
            if hw:
                out[i] = HardwareError(hw)
        return out

    async def hardware_error_poll(self) -> dict[int, HardwareError]:
        """Hardware Error Status of every joint in one sync read (the flight loop's periodic
        check: fast sync reads and sync writes carry no alert bit back)."""
        blocks = await self.bus.sync_read(70, 1, self.config.joint_ids)
        return {i: HardwareError(b[0]) for i, b in blocks.items() if b[0]}

    async def _refuse_if_faulted(self) -> None:
        faulted = set(self.bus.alerts) & set(self.all_ids)
        if faulted:
            errs = await self.hardware_errors()
            raise ArmFaultError(
                "arm in hardware error, refusing to move: "
                + ", ".join(f"ID {i}: {errs.get(i, HardwareError.NONE)!r}" for i in sorted(faulted))
            )

    # --- state and commands ----------------------------------------------------------------

    async def read_state(self) -> ArmReading:
        ids = self.config.joint_ids
        rd = self.bus.fast_sync_read if self.config.use_fast_sync_read else self.bus.sync_read
        blocks = await rd(CT.STATE_BLOCK_ADDRESS, CT.STATE_BLOCK_LENGTH, ids)
        stamp = self.clock()
        cur, vel, pos = zip(*(CT.decode_state_block(blocks[i]) for i in ids))
        d = np.array(self.config.direction, dtype=float)
        return ArmReading(
            q_rad=self.ticks_to_q(pos),
            dq_rad_s=d * np.array([CT.vel_units_to_rad_s(v) for v in vel]),
            current_a=d * np.array([CT.current_units_to_a(c) for c in cur]),
            stamp_s=stamp,
        )

    def check_limits(self, q_rad: Sequence[float]) -> np.ndarray:
        q = np.asarray(q_rad, dtype=float)
        c = self.config
        if q.shape != (len(c.joint_ids),):
            raise JointLimitError(f"command needs {len(c.joint_ids)} joint angles, got shape {q.shape}")
        for k, (v, lo, hi) in enumerate(zip(q, c.q_min_rad, c.q_max_rad)):
            if not math.isfinite(v):
                raise JointLimitError(f"joint {k + 1}: command {v} is not finite")
            if not lo <= v <= hi:
                raise JointLimitError(
                    f"joint {k + 1} (ID {c.joint_ids[k]}): command {v:.4f} rad outside [{lo:.4f}, {hi:.4f}]"
                )
        return q

    async def command(self, q_rad: Sequence[float]) -> None:
        """Goal positions for all joints in one sync write. Refuses out-of-limit commands and
        any command while a servo reports a hardware error."""
        q = self.check_limits(q_rad)
        await self._refuse_if_faulted()
        ticks = self.q_to_ticks(q)
        await self.bus.sync_write(116, 4, {i: CT.XM430["goal_position"].encode(t)
                                           for i, t in zip(self.config.joint_ids, ticks)})

    async def stream(self, samples: Sequence[tuple[float, Sequence[float]]],
                     sleep: Callable[[float], object] | None = None) -> list[ArmReading]:
        """Stream a trajectory of (time_s, q_rad) samples: each sample is checked first (the
        whole trajectory is refused if any is out of limits), then sent at its time, with a
        state read after each. ``sleep`` defaults to asyncio.sleep."""
        import asyncio

        for _, q in samples:
            self.check_limits(q)
        sleep = sleep or asyncio.sleep
        t0 = self.clock()
        out = []
        for t, q in samples:
            wait = t0 + t - self.clock()
            if wait > 0:
                await sleep(wait)
            await self.command(q)
            out.append(await self.read_state())
        return out

    async def gripper(self, closed: bool) -> None:
        """Open or close the gripper (torque on, then the goal position)."""
        gid = self.config.gripper_id
        if gid is None:
            raise JointLimitError("this arm has no gripper configured")
        await self._refuse_if_faulted()
        rad = self.config.gripper_closed_rad if closed else self.config.gripper_open_rad
        await self.bus.write(gid, 64, b"\x01")
        await self.bus.write(gid, 116, CT.XM430["goal_position"].encode(CT.rad_to_ticks(rad)))

    async def set_torque(self, on: bool) -> None:
        if on:
            await self._refuse_if_faulted()
        await self.bus.sync_write(64, 1, {i: bytes((1 if on else 0,)) for i in self.config.joint_ids})

    async def configure_profiles(self) -> None:
        c = self.config
        await self.bus.sync_write(112, 4, {i: CT.XM430["profile_velocity"].encode(c.profile_velocity)
                                           for i in c.joint_ids})
        await self.bus.sync_write(108, 4, {i: CT.XM430["profile_acceleration"].encode(c.profile_acceleration)
                                           for i in c.joint_ids})

    async def reboot_faulted(self) -> list[int]:
        """Reboot the servos that reported an alert (torque stays off afterwards)."""
        ids = sorted(set(self.bus.alerts) & set(self.all_ids))
        for i in ids:
            await self.bus.reboot(i)
        return ids
