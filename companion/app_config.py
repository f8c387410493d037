"""Companion configuration (``configs/companion/*.yaml``) and the mission file
(``configs/missions/*.yaml``), loaded once and validated; errors name file, key and line."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from aerial_common.frames import LAB_AXES_TO_NED
from aerial_common.vehicle import VehicleConfig, load_vehicle
from aerial_common.yamlio import Reader, load_yaml
from companion.control.annb import AnnbParams
from companion.control.config import load_controller_params
from companion.control.pid import PidParams
from companion.control.torque_id import TorqueIdConfigError, TorqueIdParams
from companion.estimation.estimator import EstimatorParams
from companion.headroom import BudgetParams
from companion.mocap.service import SYSTEMS, MocapParams
from companion.mocap.track import SettleParams, TrackParams
from companion.supervisor import ON_ARM_FAULT, ON_HAND_OVER, SafetyConfig

DIALECTS = ("px4", "ardupilot")


@dataclass(frozen=True, eq=False)
class CompanionConfig:
    path: str
    dialect: str
    mavlink: str
    arm_port: str | None
    vehicle: VehicleConfig
    controller: str
    controllers: dict[str, AnnbParams | PidParams]
    control_rate_hz: float
    state_timeout_s: float
    estimator: EstimatorParams
    set_guided_options: bool
    setpoint_mode: str = "rates"  # "rates" (body rates + thrust) | "attitude" (attitude + thrust)
    safety: SafetyConfig | None = None
    target_system: int = 1  # the autopilot's MAVLink system id (PX4 SITL instance N: N + 1)
    #: online identification of the firmware's torque path (companion/control/torque_id.py)
    torque_id: TorqueIdParams = TorqueIdParams()
    #: the share of each controller's torque the rate mapping asks of the firmware (absent: 1 = all)
    torque_scale: dict = field(default_factory=dict)
    #: does the loop fit this computer, measured before arming (companion/headroom.py)
    budget: BudgetParams = BudgetParams()
    #: the lab's motion capture forwarded to the autopilot (companion/mocap/); None: no mocap
    mocap: MocapParams | None = None

    def torque_scale_for(self, controller: str) -> float:
        return self.torque_scale.get(controller, 1.0)


def load_companion_config(path: str | Path) -> CompanionConfig:
    doc = load_yaml(path)
    r = Reader(doc)
    if not isinstance(doc.data, dict):
        raise doc.error((), "expected a mapping at the top level")
    r.unknown_keys((), ("dialect", "mavlink", "arm_port", "vehicle", "controller", "controllers",
                        "control_rate_hz", "state_timeout_s", "estimator", "set_guided_options",
                        "setpoint_mode", "safety", "target_system", "torque_id", "torque_scale", "budget",
                        "mocap"))
    base = Path(path).resolve().parent
    controllers = {n: load_controller_params(base / r.string(("controllers", n)))
                   for n in r.mapping(("controllers",))}
    ctrl = r.string(("controller",), choices=tuple(controllers))
    arm = r.get(("arm_port",))
    if arm is not None and not isinstance(arm, str):
        raise doc.error(("arm_port",), "expected a path or null")
    r.unknown_keys(("estimator",), ("mode", "accel_cutoff_hz", "accel_bias_cutoff_hz",
                                    "gyro_diff_cutoff_hz", "joint_bandwidth_rad_s"))
    est = {k: r.number(("estimator", k), nonnegative=True)
           for k in ("accel_cutoff_hz", "accel_bias_cutoff_hz", "gyro_diff_cutoff_hz", "joint_bandwidth_rad_s")
           if r.has(("estimator", k))}
    vehicle = load_vehicle(base / r.string(("vehicle",)))
    sgo = r.get(("set_guided_options",)) if r.has(("set_guided_options",)) else False
    if not isinstance(sgo, bool):
        raise doc.error(("set_guided_options",), "expected true or false")
    safety = _read_safety(r, base, tuple(controllers))
    torque_id = _read_torque_id(r)
    rate = r.number(("control_rate_hz",), positive=True, maximum=1000.0)
    return CompanionConfig(
        path=str(path), dialect=r.string(("dialect",), choices=DIALECTS), mavlink=r.string(("mavlink",)),
        arm_port=arm, vehicle=vehicle, controller=ctrl, controllers=controllers,
        control_rate_hz=rate,
        state_timeout_s=r.number(("state_timeout_s",), positive=True),
        estimator=EstimatorParams(mode=r.string(("estimator", "mode"), choices=("ideal", "filtered")),
                                  gravity_m_s2=vehicle.gravity_m_s2, **est),
        set_guided_options=sgo,
        setpoint_mode=r.string(("setpoint_mode",), choices=("rates", "attitude")) if r.has(("setpoint_mode",)) else "rates",
        safety=safety,
        target_system=int(r.number(("target_system",), positive=True, maximum=255)) if r.has(("target_system",)) else 1,
        torque_id=torque_id,
        torque_scale=_read_torque_scale(r, tuple(controllers)),
        budget=_read_budget(r, rate),
        mocap=_read_mocap(r, ("mocap",)) if r.has(("mocap",)) and r.get(("mocap",)) is not None else None,
    )


def load_mocap_params(path: str | Path) -> MocapParams:
    """A lab's motion-capture set-up on its own (``configs/labs/*.yaml``, the keys of a companion
    config's ``mocap`` section at the top level): ``companion fly --mocap FILE``."""
    doc = load_yaml(path)
    if not isinstance(doc.data, dict):
        raise doc.error((), "expected a mapping at the top level")
    return _read_mocap(Reader(doc), ())


def with_mocap_address(cfg: CompanionConfig, address: str) -> CompanionConfig:
    """``cfg`` with its lab's host and port from ``HOST:PORT`` (``--mocap-address``); ValueError
    naming the input when it is not one, or when the config has no lab."""
    host, _, port = address.rpartition(":")
    if cfg.mocap is None or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--mocap-address {address!r}: expected HOST:PORT, with a mocap set-up "
                         "(--mocap FILE or the config's mocap section)")
    return dataclasses.replace(cfg, mocap=dataclasses.replace(cfg.mocap, host=host, port=int(port)))


_MOCAP_KEYS = ("system", "host", "port", "body", "lab_axes", "lab_heading_deg", "position_std_m", "rotation_std_rad",
               "connect_timeout_s", "forward_rate_hz", "lost_after_s", "stale_after_s", "jump_m", "max_speed_m_s",
               "min_rate_hz",
               "land_after_lost_s", "origin_lat_lon_alt", "stream_rate_hz", "settled_within_m", "settled_for_s")


def _read_mocap(r: Reader, k: tuple) -> MocapParams:
    """A ``mocap`` section (companion/mocap/) at key path ``k``; every key is required, so a
    lab's set-up is written out whole."""
    r.unknown_keys(k, _MOCAP_KEYS)
    for name in _MOCAP_KEYS:
        r.get(k + (name,))
    origin = r.get(k + ("origin_lat_lon_alt",))
    if origin is not None:
        o = r.array(k + ("origin_lat_lon_alt",), (3,))
        if not (-90 <= o[0] <= 90 and -180 <= o[1] <= 180):
            raise r.doc.error(k + ("origin_lat_lon_alt",), f"latitude / longitude out of range: {o.tolist()}")
        origin = (float(o[0]), float(o[1]), float(o[2]))
    stream = r.get(k + ("stream_rate_hz",))
    stream = None if stream is None else r.number(k + ("stream_rate_hz",), positive=True, maximum=2000.0)
    port = r.integer(k + ("port",), minimum=1)
    if port > 65535:
        raise r.doc.error(k + ("port",), f"must be <= 65535, got {port}")
    track = TrackParams(forward_rate_hz=r.number(k + ("forward_rate_hz",), positive=True, maximum=1000.0),
                        lost_after_s=r.number(k + ("lost_after_s",), positive=True),
                        stale_after_s=r.number(k + ("stale_after_s",), positive=True),
                        jump_m=r.number(k + ("jump_m",), positive=True),
                        max_speed_m_s=r.number(k + ("max_speed_m_s",), positive=True),
                        min_rate_hz=r.number(k + ("min_rate_hz",), positive=True))
    return MocapParams(system=r.string(k + ("system",), choices=SYSTEMS), host=r.string(k + ("host",)), port=port,
                       body=r.string(k + ("body",)), lab_axes=r.string(k + ("lab_axes",), choices=tuple(LAB_AXES_TO_NED)),
                       lab_heading_deg=r.number(k + ("lab_heading_deg",), minimum=-180.0, maximum=360.0),
                       position_std_m=r.number(k + ("position_std_m",), positive=True),
                       rotation_std_rad=r.number(k + ("rotation_std_rad",), positive=True),
                       connect_timeout_s=r.number(k + ("connect_timeout_s",), positive=True, maximum=60.0),
                       land_after_lost_s=r.number(k + ("land_after_lost_s",), positive=True), stream_rate_hz=stream,
                       settle=SettleParams(within_m=r.number(k + ("settled_within_m",), positive=True),
                                           for_s=r.number(k + ("settled_for_s",), nonnegative=True, maximum=60.0)),
                       track=track, origin_lat_lon_alt=origin)


def _read_budget(r: Reader, rate_hz: float) -> BudgetParams:
    """The optional ``budget`` section (companion/headroom.py); absent keys take the defaults."""
    k = ("budget",)
    if not r.has(k):
        return BudgetParams()
    r.unknown_keys(k, ("enabled", "fallback_rate_hz", "max_load", "probe_s"))
    kw = {}
    if r.has(k + ("enabled",)):
        v = r.get(k + ("enabled",))
        if not isinstance(v, bool):
            raise r.doc.error(k + ("enabled",), "expected true or false")
        kw["enabled"] = v
    if r.has(k + ("fallback_rate_hz",)) and r.get(k + ("fallback_rate_hz",)) is not None:
        fb = r.number(k + ("fallback_rate_hz",), positive=True)
        if fb >= rate_hz:
            raise r.doc.error(k + ("fallback_rate_hz",), f"must be below control_rate_hz ({rate_hz:g}), got {fb:g}")
        kw["fallback_rate_hz"] = fb
    if r.has(k + ("max_load",)):
        kw["max_load"] = r.number(k + ("max_load",), positive=True, maximum=1.0)
    if r.has(k + ("probe_s",)):
        kw["probe_s"] = r.number(k + ("probe_s",), positive=True, maximum=30.0)
    return BudgetParams(**kw)


def _read_torque_scale(r: Reader, controllers: tuple[str, ...]) -> dict[str, float]:
    """``torque_scale: {controller: share}``; controllers not named ask for all of their torque."""
    if not r.has(("torque_scale",)):
        return {}
    r.mapping(("torque_scale",))
    r.unknown_keys(("torque_scale",), controllers)
    return {n: r.number(("torque_scale", n), positive=True, maximum=1.5) for n in r.mapping(("torque_scale",))}


_TORQUE_ID_KEYS = ("enabled", "apply", "window_s", "max_lag_cycles", "gain_bounds", "min_excitation_nm", "min_r2",
                   "trust_after_s", "fit_every", "apply_offset", "offset_max_nm")


def _read_torque_id(r: Reader) -> TorqueIdParams:
    """The optional ``torque_id`` section; absent keys take TorqueIdParams' defaults."""
    if not r.has(("torque_id",)):
        return TorqueIdParams()
    r.unknown_keys(("torque_id",), _TORQUE_ID_KEYS)
    kw = {}
    for k in ("enabled", "apply", "apply_offset"):
        if r.has(("torque_id", k)):
            v = r.get(("torque_id", k))
            if not isinstance(v, bool):
                raise r.doc.error(("torque_id", k), "expected true or false")
            kw[k] = v
    for k in ("window_s", "min_excitation_nm", "min_r2", "trust_after_s", "offset_max_nm"):
        if r.has(("torque_id", k)):
            kw[k] = r.number(("torque_id", k), nonnegative=True)
    for k, lo in (("max_lag_cycles", 0), ("fit_every", 1)):
        if r.has(("torque_id", k)):
            kw[k] = r.integer(("torque_id", k), minimum=lo)
    if r.has(("torque_id", "gain_bounds")):
        kw["gain_bounds"] = tuple(float(x) for x in r.array(("torque_id", "gain_bounds"), (2,)))
    try:
        return TorqueIdParams(**kw)
    except TorqueIdConfigError as exc:
        raise r.doc.error(("torque_id",), str(exc)) from exc


_SAFETY_KEYS = ("link_stale_periods", "link_lost_s", "arm_fault_cycles", "arm_tracking_limit_rad",
                "arm_timeout_s", "on_arm_fault", "arm_fault_controllers", "fallback_controller",
                "max_tilt_rad", "max_rates_rad_s", "thrust_norm_range", "signing_key_file", "on_hand_over")


def _read_safety(r: Reader, base: Path, controllers: tuple[str, ...]) -> SafetyConfig:
    k = ("safety",)
    r.unknown_keys(k, _SAFETY_KEYS)
    for name in _SAFETY_KEYS:
        r.get(k + (name,))  # every key is required: a missing one is named with its line
    rates = r.array(k + ("max_rates_rad_s",), (3,))
    thr = r.array(k + ("thrust_norm_range",), (2,))
    if not 0.0 <= thr[0] < thr[1] <= 1.0:
        raise r.doc.error(k + ("thrust_norm_range",), "need 0 <= min < max <= 1")
    if not (rates > 0).all():
        raise r.doc.error(k + ("max_rates_rad_s",), "rate limits must be > 0")
    key_file = r.get(k + ("signing_key_file",))
    if key_file is not None and not isinstance(key_file, str):
        raise r.doc.error(k + ("signing_key_file",), "expected a path or null")
    return SafetyConfig(
        link_stale_periods=r.integer(k + ("link_stale_periods",), minimum=1),
        link_lost_s=r.number(k + ("link_lost_s",), positive=True),
        arm_fault_cycles=r.integer(k + ("arm_fault_cycles",), minimum=1),
        arm_tracking_limit_rad=r.number(k + ("arm_tracking_limit_rad",), positive=True),
        arm_timeout_s=r.number(k + ("arm_timeout_s",), positive=True, maximum=1.0),
        on_arm_fault=r.string(k + ("on_arm_fault",), choices=ON_ARM_FAULT),
        arm_fault_controllers={n: r.string(k + ("arm_fault_controllers", n), choices=controllers)
                               for n in r.mapping(k + ("arm_fault_controllers",))},
        fallback_controller=r.string(k + ("fallback_controller",), choices=controllers),
        max_tilt_rad=r.number(k + ("max_tilt_rad",), positive=True, maximum=1.4),
        max_rates_frd_rad_s=tuple(float(v) for v in rates),
        thrust_norm_min=float(thr[0]), thrust_norm_max=float(thr[1]),
        signing_key_file=str((base / key_file).resolve()) if key_file else None,
        on_hand_over=r.string(k + ("on_hand_over",), choices=ON_HAND_OVER),
    )
