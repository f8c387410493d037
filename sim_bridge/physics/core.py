"""The truth plant as an external physics engine for real autopilot firmware.

:class:`PhysicsCore` is what both firmware backends share: it takes the firmware's per-motor
commands (throttle 0..1, in the firmware's motor order), maps them onto the plant's rotors
(:mod:`.airframes`), steps the plant and the arm's virtual servos by the firmware's frame time,
and samples the sensor models. It opens nothing; the backends (:mod:`.servers`) move bytes.

Throttle to rotor: ``omega_cmd = throttle * max_speed_rad_s``, so thrust = ``T_max *
throttle^2`` (a fixed-pitch propeller on an ESC that regulates speed). This is PX4's control
allocation model (``CA_ROTORn_CT``: thrust = CT * u^2, with ``THR_MDL_FAC = 1``); ArduPilot's
default curve (spin 0.15..0.95, ``MOT_THST_EXPO 0.65``) fits it within 2.5 % of full thrust.
Where the firmware's curve is off, its integrators take up the difference, as on a real airframe.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from aerial_common.measurements import VehicleMeasurement
from aerial_common.vehicle import VehicleConfig
from sim_bridge.armed_plant import step_with_arm
from sim_bridge.dxl.bus import VirtualDxlBus
from sim_bridge.faults.injector import PLANT_ONLY_KINDS, FaultInjector
from sim_bridge.faults.schedule import FaultSchedule
from sim_bridge.physics.airframes import MotorMap, motor_map
from sim_bridge.plant.build import BuiltVehicle
from sim_bridge.plant.disturbances import PayloadGrasp
from sim_bridge.plant.plant import PlantParams, PlantState, initial_state, on_ground
from sim_bridge.plant.rotors import rotor_wrench_frd
from sim_bridge.plant.sensors import Channel, SensorConfig, SensorSuite

FIRMWARES = ("ardupilot", "px4")

#: What ``sim-bridge physics`` gives the firmware unless told otherwise: a Pixhawk-class IMU,
#: compass and barometer, never exactly constant. Real firmware needs this: PX4's sensor
#: validators (``DataValidator``: a value unchanged for 20 samples is STALE) drop exactly
#: constant gyro, accel, mag and baro, its heading never aligns and arming is refused.
#: Figures chosen within the datasheet ranges of ICM-42688-P / BMI088-class IMUs (gyro noise
#: density 2.8 mdps/sqrt(Hz) over a ~100 Hz band ~ 0.005 rad/s; accel 70-160 ug/sqrt(Hz) ~ 0.02-
#: 0.05 m/s^2), an IST8310 / RM3100-class compass (the field's direction noise, 2 mrad, through
#: the attitude channel), and a baro's altitude noise through the position channel (5 mm).
FIRMWARE_SENSORS = SensorConfig(
    position=Channel(noise_std=0.005),        # m: baro altitude and GPS position
    attitude=Channel(noise_std=0.002),        # rad: the magnetometer field direction
    gyro=Channel(noise_std=0.005, bias=0.002),  # rad/s
    accel=Channel(noise_std=0.05, bias=0.02),   # m/s^2
    seed=1,
)


@dataclass(frozen=True)
class PhysicsConfig:
    vehicle: VehicleConfig
    firmware: str  # "ardupilot" | "px4": whose motor order the commands are in
    #: sensor models (None: the plant's truth)
    sensors: SensorConfig | None = None
    start_pos_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_yaw_rad: float = 0.0
    #: flat ground at NED z = 0 (the firmware boots on the ground); None: no ground (tests)
    ground: bool = True
    #: the plant steps at most this long per integration step; a frame is split evenly
    max_substep_s: float = 0.001
    #: geodetic origin of the local NED frame (PX4 SITL's default home, Zurich)
    origin_lat_deg: float = 47.397742
    origin_lon_deg: float = 8.545594
    origin_alt_m: float = 488.0
    #: Earth's field in NED at the origin (gauss): WMM-2025 at the default home (declination
    #: 3.3 deg E, inclination 63.5 deg, 0.48 G). Change it with the origin, or the firmware's
    #: compass consistency checks against its own WMM table will fail.
    mag_ned_gauss: tuple[float, float, float] = (0.2137, 0.0123, 0.4296)
    #: plant-side faults (configs/faults/*.yaml): Dynamixel, IMU, gusts, payload, rotor loss.
    #: MAVLink and mode faults belong to the firmware's own links and are refused here.
    faults: FaultSchedule | None = None
    #: the aircraft as built (configs/builds/*.yaml): then ``vehicle`` is the build's, and the
    #: rotors' spread, the centroid, the drag, the battery's sag and its payload fly too
    build: BuiltVehicle | None = None

    def __post_init__(self):
        if self.build is not None and self.vehicle is not self.build.vehicle:
            raise ValueError(f"a build's physics flies the build's vehicle ({self.build.source}), not {self.vehicle.name}")
        if self.faults is not None:
            bad = sorted({f.kind for f in self.faults.faults if f.kind not in PLANT_ONLY_KINDS})
            if bad:
                raise ValueError(f"{self.faults.source}: {bad} cannot be injected by the physics backend "
                                 f"(the firmware owns its MAVLink links and modes); plant faults: "
                                 f"{list(PLANT_ONLY_KINDS)}")
        if self.firmware not in FIRMWARES:
            raise ValueError(f"firmware must be one of {FIRMWARES}, got {self.firmware!r}")
        if not self.max_substep_s > 0:
            raise ValueError(f"max_substep_s must be > 0, got {self.max_substep_s}")


@dataclass
class PhysicsStats:
    frames: int = 0
    resets: int = 0


class PhysicsCore:
    def __init__(self, cfg: PhysicsConfig):
        self.cfg = cfg
        k = cfg.vehicle.rotors.count
        self.faults = FaultInjector(cfg.faults, cfg.max_substep_s, k) if cfg.faults is not None else None
        b = cfg.build
        built = {} if b is None else {"rotor_thrust_scale": b.rotor_thrust_scale, "rotor_torque_scale": b.rotor_torque_scale,
                                      "uav_cog_frd_m": b.uav_cog_frd_m, "drag_frd_n_per_m_s": b.drag_frd_n_per_m_s}
        self.plant = PlantParams(cfg.vehicle, actuator_mode="rotors", joint_mode="servo",
                                 ground_z_ned_m=0.0 if cfg.ground else None, **built,
                                 **({"disturbances": self.faults.disturbances()} if self.faults else {}))
        self._disturbances0 = self.plant.disturbances
        self.motors: MotorMap = motor_map(cfg.firmware, self.plant.rotors)
        self.bus = VirtualDxlBus.open_manipulator_x()
        self.stats = PhysicsStats()
        #: called with the new truth state after every frame (the mocap camera); they do no I/O
        #: that can wait
        self.observers: list = []
        self.reset()
        self.start_mission(0.0)

    def start_mission(self, t_s: float) -> None:
        """The mission's clock starts at physics time ``t_s`` (math.inf: not yet): the fault
        schedule's, and the build's undeclared payload's grasp."""
        self.faults_t0_s = t_s
        b = self.cfg.build
        if b is not None and b.payload is not None:
            grasp = PayloadGrasp(b.payload.mass_kg, t_s + b.payload.grasp_at_mission_s)
            self.plant.disturbances = dataclasses.replace(
                self._disturbances0, payloads=(*self._disturbances0.payloads, grasp))

    def reset(self) -> None:
        """Back to the start pose at t = 0 (the firmware restarted). The arm's servos keep
        their state, as a real arm does when the flight controller reboots."""
        self.state: PlantState = initial_state(self.plant, self.cfg.start_pos_ned_m, self.cfg.start_yaw_rad,
                                               np.zeros(self.cfg.vehicle.arm.n_joints), hover=False)
        self.bus.time_s = 0.0
        self._suite = SensorSuite(self.cfg.sensors or SensorConfig(), self.cfg.vehicle.gravity_m_s2)
        self.measurement: VehicleMeasurement = self._suite.sample_vehicle(self.state)
        self.throttle_plant = np.zeros(self.plant.rotors.count)

    @property
    def t_s(self) -> float:
        return self.state.t_s

    @property
    def on_ground(self) -> bool:
        return on_ground(self.state, self.plant)

    def step(self, throttle_fw: np.ndarray, dt_s: float) -> VehicleMeasurement:
        """Advance by ``dt_s`` with motor throttles (k,) 0..1 in the firmware's motor order;
        returns the sensor sample at the new time."""
        k = self.plant.rotors.count
        th = np.asarray(throttle_fw, dtype=float)
        if th.shape != (k,):
            raise ValueError(f"throttle has shape {th.shape}, the airframe has {k} motors")
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError(f"frame time must be > 0, got {dt_s}")
        # NaN -> 0, then 0..1 (one where: nan_to_num + clip cost a tenth of the frame)
        self.throttle_plant = self.motors.to_plant(np.where(th >= 0.0, np.minimum(th, 1.0), 0.0))
        speeds = self.throttle_plant * self.cfg.vehicle.rotors.max_speed_rad_s
        if self.cfg.build is not None:
            speeds = speeds * self.cfg.build.speed_scale(self.t_s)
        fi = self.faults
        tf = self.t_s - self.faults_t0_s  # the fault schedule's clock
        if fi is not None:
            fi.tick(tf)
            fi.apply_bus(tf, self.bus)
            speeds = speeds * fi.rotor_speed_scale(tf)
        n = max(1, math.ceil(dt_s / self.cfg.max_substep_s - 1e-9))
        self.state = step_with_arm(self.state, self.plant, self.bus, speeds, dt_s / n, n)
        self.measurement = self._suite.sample_vehicle(self.state)
        if fi is not None:
            self.measurement = fi.imu(tf, self.measurement)
        self.stats.frames += 1
        for obs in self.observers:
            obs(self.state)
        return self.measurement

    def commanded_wrench(self) -> tuple[float, np.ndarray]:
        """Collective thrust (N) and body torque (N m, FRD) the current throttles ask for
        (at steady rotor speed), for the truth log."""
        w = rotor_wrench_frd(self.plant.rotors, self.throttle_plant * self.cfg.vehicle.rotors.max_speed_rad_s)
        return float(-w[2]), w[3:]
