"""The lab's cameras as a model: the plant's truth pose -> the frames the mocap server sends.

Each frame is the truth at its capture time (the physics frame at or after it), written in the
lab's axes and units (mm, a rotation matrix stored column-major, as QTM's 6D component has
them), with white position and small-angle rotation noise, short random occlusions and
scheduled outages (body not solved: NaN, as QTM sends it), and held back ``latency_s`` before
it is due on the wire. No I/O: :mod:`.qtm_server` sends what :meth:`MocapCamera.observe` hands back.

The lab's axes, written here from the lab's own definitions and on purpose not with the
companion's conversion (so a test of one against the other means something):
``z_up`` (QTM, Vicon): X north, Y west, Z up; a body's axes forward, left, up.
``y_up`` (OptiTrack Motive): X north, Y up, Z east; a body's axes forward, up, right.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sim_bridge.mocap.profile import MocapProfile

#: lab vector = M @ NED vector (and body-in-lab axes = M @ FRD axes)
_LAB_FROM_NED = {
    "z_up": np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]),
    "y_up": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}
_NAN_POSE = ((math.nan,) * 3, (math.nan,) * 9, math.nan)


@dataclass(frozen=True)
class BodySample:
    """One rigid body in one frame, as the lab reports it (NaN everywhere: not seen)."""

    pos_lab_mm: tuple[float, float, float]
    rot_lab_colmajor: tuple[float, ...]  # 9: R(lab <- body) stored column by column
    residual_mm: float


@dataclass(frozen=True)
class MocapFrame:
    frame_number: int
    capture_t_s: float  # physics time the cameras saw it
    due_t_s: float  # physics time it leaves the server (capture + latency)
    bodies: tuple[BodySample, ...]


@dataclass
class CameraStats:
    frames: int = 0
    occluded: int = 0  # body-frames not solved by a short occlusion
    outage: int = 0  # body-frames not solved by a scheduled outage


def lab_pose(axes: str, pos_ned_m: np.ndarray, R_frd2ned: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Truth NED position (m) and body FRD -> NED rotation -> the lab's position (mm) and
    R(lab <- body in the lab's body axes), both noise-free."""
    M = _LAB_FROM_NED[axes]
    return 1000.0 * (M @ pos_ned_m), M @ R_frd2ned @ M.T


class MocapCamera:
    """Frames at ``rate_hz`` of physics time. ``outages_t0_s``: physics time the outage
    schedule counts from (inf: not started; see :meth:`start_outages`)."""

    def __init__(self, profile: MocapProfile, outages_t0_s: float = 0.0):
        self.profile = profile
        self.period_s = 1.0 / profile.rate_hz
        self.outages_t0_s = outages_t0_s
        self.stats = CameraStats()
        self._rng = np.random.default_rng(profile.seed)
        self._next_capture_s = 0.0
        self._occluded_until_s = -math.inf
        self._queue: collections.deque[MocapFrame] = collections.deque()

    def start_outages(self, t_s: float) -> None:
        self.outages_t0_s = t_s

    def restart(self, t_s: float) -> None:
        """The physics restarted at ``t_s`` (the firmware rebooted): frames from there on."""
        self._queue.clear()
        self._next_capture_s = t_s

    def _rebooted(self, t_s: float) -> bool:
        return t_s < self._next_capture_s - 2 * self.period_s  # the physics went back to 0

    def capture_due(self, t_s: float) -> bool:
        """Whether :meth:`observe` at ``t_s`` captures a frame (and so reads the poses): a
        caller whose poses cost something builds them only then."""
        return t_s >= self._next_capture_s - 1e-9 or self._rebooted(t_s)

    def _in_outage(self, t_s: float) -> bool:
        tau = t_s - self.outages_t0_s
        return any(o.start_s <= tau < o.start_s + o.duration_s for o in self.profile.outages)

    def _occluded(self, t_s: float) -> bool:
        p = self.profile
        if t_s < self._occluded_until_s:
            return True
        if p.occlusion_rate_hz > 0 and self._rng.random() < p.occlusion_rate_hz * self.period_s:
            self._occluded_until_s = t_s + p.occlusion_s
            return p.occlusion_s > 0
        return False

    def _sample(self, pos_ned_m: np.ndarray, R_frd2ned: np.ndarray, t_s: float, occluded: bool) -> BodySample:
        p = self.profile
        if self._in_outage(t_s):
            self.stats.outage += 1
            return BodySample(*_NAN_POSE)
        if occluded:
            self.stats.occluded += 1
            return BodySample(*_NAN_POSE)
        pos_mm, R = lab_pose(p.lab_axes, pos_ned_m, R_frd2ned)
        pos_mm = pos_mm + 1000.0 * p.position_noise_m * self._rng.standard_normal(3)
        if p.rotation_noise_rad > 0:
            R = Rotation.from_rotvec(p.rotation_noise_rad * self._rng.standard_normal(3)).as_matrix() @ R
        residual = abs(float(self._rng.normal(0.0, 1000.0 * p.position_noise_m))) if p.position_noise_m else 0.0
        return BodySample(tuple(float(v) for v in pos_mm), tuple(float(v) for v in R.flatten(order="F")), residual)

    def observe(self, t_s: float, poses: dict[str, tuple[np.ndarray, np.ndarray]]) -> list[MocapFrame]:
        """The plant at physics time ``t_s`` -> the frames due on the wire by then, oldest first.
        ``poses``: per body source of the profile (``vehicle``, ``end_effector``), its position
        NED (m) and its rotation to NED. Every capture instant passed since the last call is a
        frame of these poses (physics frames are 1-4 ms, capture periods 3-10 ms). Short
        occlusions hide every body at once (an arm passing in front of a camera cluster)."""
        p = self.profile
        if self._rebooted(t_s):
            self.restart(t_s)
        while self._next_capture_s <= t_s + 1e-9:
            tc = self._next_capture_s
            occluded = self._occluded(tc)
            bodies = tuple(self._sample(*poses[src], tc, occluded) for _, src in p.bodies)
            self.stats.frames += 1
            self._queue.append(MocapFrame(self.stats.frames, tc, tc + p.latency_s, bodies))
            self._next_capture_s = tc + self.period_s
        out = []
        while self._queue and self._queue[0].due_t_s <= t_s + 1e-9:
            out.append(self._queue.popleft())
        return out
