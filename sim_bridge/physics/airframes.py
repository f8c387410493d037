"""Firmware motor order -> the plant's rotors, for hexa X and quad X.

Each firmware numbers its motors its own way; the plant numbers rotors by azimuth
(:mod:`sim_bridge.plant.rotors`). The tables below are the firmware's frame definitions,
copied as data from their sources, and the mapping is *computed* by matching each motor's
azimuth and spin to a plant rotor, so a table and the plant that disagree fail loudly instead
of flying mirrored.

Angles: degrees from the nose, positive clockwise seen from above (towards the right wing),
as ArduPilot's ``add_motor(motor, angle_deg, yaw_factor, test_order)`` writes them.
Spin: ``"ccw"`` / ``"cw"`` seen from above. A CCW propeller's drag torque on the body is
clockwise seen from above, i.e. +z FRD (nose right): the plant's ``spin = +1``.

* ArduPilot: ``libraries/AP_Motors/AP_MotorsMatrix.cpp``, ``setup_motors``:
  FRAME_CLASS 1 (quad) / FRAME_TYPE 1 (X): M1 45 CCW, M2 -135 CCW, M3 -45 CW, M4 135 CW;
  FRAME_CLASS 2 (hexa) / FRAME_TYPE 1 (X): M1 90 CW, M2 -90 CCW, M3 -30 CW, M4 150 CCW,
  M5 30 CCW, M6 -150 CW. The mixer adds ``roll_in * cos(angle + 90)`` +
  ``pitch_in * cos(angle)`` + ``yaw_in * (+1 CCW | -1 CW)`` to each motor.
* PX4: airframes 4001 (Generic Quadcopter) and 6001 (Generic Hexarotor x geometry), geometry
  files ``src/lib/mixer/MultirotorMixer/geometries/quad_x.toml`` / ``hex_x.toml`` (the same
  positions as the newer ``CA_ROTORn_PX/PY`` defaults; ``CA_ROTORn_KM`` > 0 means CCW):
  quad: front_right CCW, rear_left CCW, front_left CW, rear_right CW;
  hexa: mid_right CW, mid_left CCW, front_left CW, rear_right CCW, front_right CCW,
  rear_left CW. Both firmwares use the same order for these two frames.

Output i of the firmware (ArduPilot SERVOi with SERVOi_FUNCTION = Motor i, the JSON packet's
``pwm[i-1]``; PX4 ``HIL_ACTUATOR_CONTROLS.controls[i-1]`` with HIL_ACT_FUNCi = Motor i) is motor i.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.plant.rotors import RotorGeometry


class AirframeError(ValueError):
    pass


@dataclass(frozen=True)
class MotorDef:
    angle_deg: float  # from the nose, clockwise seen from above
    spin: str  # "ccw" | "cw", seen from above

    @property
    def yaw_factor(self) -> float:
        return 1.0 if self.spin == "ccw" else -1.0


# (firmware, plant frame) -> motor 1..k
FIRMWARE_FRAMES: dict[tuple[str, str], tuple[MotorDef, ...]] = {
    ("ardupilot", "quad_x"): (MotorDef(45, "ccw"), MotorDef(-135, "ccw"), MotorDef(-45, "cw"),
                              MotorDef(135, "cw")),
    ("ardupilot", "hexa_x"): (MotorDef(90, "cw"), MotorDef(-90, "ccw"), MotorDef(-30, "cw"),
                              MotorDef(150, "ccw"), MotorDef(30, "ccw"), MotorDef(-150, "cw")),
    ("px4", "quad_x"): (MotorDef(45, "ccw"), MotorDef(-135, "ccw"), MotorDef(-45, "cw"),
                        MotorDef(135, "cw")),
    ("px4", "hexa_x"): (MotorDef(90, "cw"), MotorDef(-90, "ccw"), MotorDef(-30, "cw"),
                        MotorDef(150, "ccw"), MotorDef(30, "ccw"), MotorDef(-150, "cw")),
}

@dataclass(frozen=True, eq=False)
class MotorMap:
    """``plant_index[i]`` is the plant rotor driven by firmware output i (0-based)."""

    firmware: str
    frame: str
    motors: tuple[MotorDef, ...]
    plant_index: np.ndarray  # (k,) int

    def to_plant(self, per_motor: np.ndarray) -> np.ndarray:
        """Firmware-ordered values (k,) -> plant-ordered (k,)."""
        out = np.empty(len(self.plant_index))
        out[self.plant_index] = per_motor
        return out


def motor_map(firmware: str, geom: RotorGeometry) -> MotorMap:
    frame = geom.params.frame
    try:
        motors = FIRMWARE_FRAMES[(firmware, frame)]
    except KeyError:
        raise AirframeError(f"no {firmware} motor table for frame {frame!r}; known: "
                            f"{sorted(FIRMWARE_FRAMES)}") from None
    plant_az = np.degrees(np.arctan2(geom.positions_frd_m[:, 1], geom.positions_frd_m[:, 0])) % 360.0
    index = []
    for i, m in enumerate(motors):
        d = np.abs((plant_az - m.angle_deg % 360.0 + 180.0) % 360.0 - 180.0)
        j = int(np.argmin(d))
        if d[j] > 1.0:
            raise AirframeError(f"{firmware} {frame} motor {i + 1} at {m.angle_deg} deg has no plant rotor")
        if geom.spin[j] != m.yaw_factor:
            raise AirframeError(f"{firmware} {frame} motor {i + 1} spins {m.spin} but plant rotor {j} "
                                f"has spin {geom.spin[j]:+.0f}")
        index.append(j)
    if len(set(index)) != len(index):
        raise AirframeError(f"{firmware} {frame}: two motors map to one plant rotor ({index})")
    return MotorMap(firmware, frame, motors, np.array(index))

