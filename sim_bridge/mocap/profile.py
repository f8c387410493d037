"""A motion-capture profile (``configs/mocap/*.yaml``): what the lab's system delivers.

Every figure has a unit in its name; the shipped profiles say where each value comes from.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from aerial_common.yamlio import Reader, load_yaml

#: lab axis conventions the camera model can write (``lab_axes``): QTM's and Vicon's default
#: global frame is Z up; OptiTrack Motive's is Y up
LAB_AXES = ("z_up", "y_up")
_KEYS = ("system", "lab_axes", "rate_hz", "latency_s", "position_noise_m", "rotation_noise_rad",
         "occlusion_rate_hz", "occlusion_s", "outages", "seed", "bodies")
#: what a body of the profile follows on the plant: the vehicle's body frame (FRD at its
#: centroid), or the arm's tool-centre point with link 4's axes
BODY_SOURCES = ("vehicle", "end_effector")


@dataclass(frozen=True)
class Outage:
    """No body is seen from ``start_s`` for ``duration_s`` (s, on the outage clock: physics
    time from the schedule's start): someone walked through the volume."""

    start_s: float
    duration_s: float


@dataclass(frozen=True)
class MocapProfile:
    source: str
    lab_axes: str
    rate_hz: float
    latency_s: float  # capture -> the frame leaves the mocap server
    position_noise_m: float  # white, per axis, 1 sigma
    rotation_noise_rad: float  # white small-angle rotation, per axis, 1 sigma
    occlusion_rate_hz: float  # short marker occlusions start this often (Poisson)
    occlusion_s: float  # each lasts this long
    outages: tuple[Outage, ...]
    seed: int
    bodies: tuple[tuple[str, str], ...]  # (name the lab gives it, what it follows)

    def __post_init__(self):
        if self.lab_axes not in LAB_AXES:
            raise ValueError(f"{self.source}: lab_axes must be one of {LAB_AXES}, got {self.lab_axes!r}")
        if not self.bodies:
            raise ValueError(f"{self.source}: no bodies")


def load_mocap_profile(path: str | Path) -> MocapProfile:
    doc = load_yaml(path)
    r = Reader(doc)
    r.unknown_keys((), _KEYS)
    r.string(("system",), choices=("qtm",))
    outages = []
    for i, _ in enumerate(r.sequence(("outages",))):
        pair = r.array(("outages", i), (2,))
        if pair[0] < 0 or pair[1] <= 0:
            raise doc.error(("outages", i), f"expected [start_s >= 0, duration_s > 0], got {pair.tolist()}")
        outages.append(Outage(float(pair[0]), float(pair[1])))
    bodies = tuple((str(name), r.string(("bodies", name), choices=BODY_SOURCES)) for name in r.mapping(("bodies",)))
    return MocapProfile(
        source=str(path),
        lab_axes=r.string(("lab_axes",), choices=LAB_AXES),
        rate_hz=r.number(("rate_hz",), minimum=1.0, maximum=2000.0),
        latency_s=r.number(("latency_s",), nonnegative=True, maximum=1.0),
        position_noise_m=r.number(("position_noise_m",), nonnegative=True),
        rotation_noise_rad=r.number(("rotation_noise_rad",), nonnegative=True),
        occlusion_rate_hz=r.number(("occlusion_rate_hz",), nonnegative=True),
        occlusion_s=r.number(("occlusion_s",), nonnegative=True),
        outages=tuple(outages),
        seed=r.integer(("seed",), minimum=0),
        bodies=bodies,
    )
