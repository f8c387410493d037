"""The firmware-log readers on files written from the formats' specifications
(:mod:`.logwriters`) with known contents, the clock alignment on a known offset, and their
errors. The readers on the real firmwares' own logs: tests/sim_bridge/firmware/test_real_firmware.py."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from companion.fwlog import FirmwareLogError, align_clocks, find_firmware_log, read_firmware_log
from tests.companion.fwlog.logwriters import DataflashWriter, ULogWriter

T_US = np.arange(0, 4_000_000, 4000) + 1_000_000  # 1..5 s at 250 Hz


def _roll_pitch(t_s):
    return 0.05 * np.sin(2 * math.pi * 0.7 * t_s), 0.03 * np.sin(2 * math.pi * 1.3 * t_s + 0.4)


def _quat(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2),
                              math.cos(yaw / 2), math.sin(yaw / 2))
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def _px4_log(path):
    w = ULogWriter()
    w.info("char[7]", "ver_sw", b"abc1234")
    w.topic("vehicle_attitude", [("float[4]", "q")])
    w.topic("vehicle_rates_setpoint", [("float", "roll"), ("float", "pitch"), ("float", "yaw")])
    w.topic("actuator_motors", [("float[12]", "control")])
    w.topic("vehicle_thrust_setpoint", [("float[3]", "xyz")])
    for t in T_US:
        r, p = _roll_pitch(t * 1e-6)
        w.write("vehicle_attitude", int(t), *_quat(r, p, 0.3))
        w.write("vehicle_rates_setpoint", int(t), 0.1, -0.2, 0.05)
        w.write("actuator_motors", int(t), 0.0, 0.5, 1.0, 0.25, *([math.nan] * 8))
        w.write("vehicle_thrust_setpoint", int(t), 0.0, 0.0, -0.45)
    return w.save(path)


def test_a_px4_ulog_is_read_into_named_signals_in_si_units(tmp_path):
    log = read_firmware_log(_px4_log(tmp_path / "a.ulg"))
    assert log.firmware == "px4" and log.version == "abc1234"
    att = log.get("rpy_rad")
    r, p = _roll_pitch(att.t_boot_s)
    assert_allclose(att.t_boot_s, T_US * 1e-6)
    assert_allclose(att.values[:, 0], r, atol=1e-6)
    assert_allclose(att.values[:, 1], p, atol=1e-6)
    assert_allclose(att.values[:, 2], 0.3, atol=1e-6)
    assert_allclose(log.get("rate_sp_frd_rad_s").values[0], (0.1, -0.2, 0.05), rtol=1e-6)
    m = log.get("motor_norm")  # the NaN slots are not motors
    assert m.labels == ("motor 1", "motor 2", "motor 3", "motor 4")
    assert_allclose(m.values[0], (0.0, 0.5, 1.0, 0.25))
    assert_allclose(log.get("thrust_sp_norm").values[:, 0], 0.45, rtol=1e-6)  # -z: up is positive thrust
    assert log.get("rpy_rad").rate_hz == pytest.approx(250.0)
    with pytest.raises(FirmwareLogError, match="no torque_sp_norm .*vehicle_torque_setpoint"):
        log.get("torque_sp_norm")


def _ap_log(path, units=True, roll_unit="d"):
    w = DataflashWriter()
    w.define(129, "PARM", "QNf", "TimeUS,Name,Value")
    w.define(130, "ATT", "Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
    w.define(131, "RATE", "Qfffffffff", "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut")
    w.define(132, "RCOU", "QHHHHHHHH", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8")
    if units:
        w.define(133, "UNIT", "QbZ", "TimeUS,Id,Label")
        w.define(134, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds")
        w.write("UNIT", 0, ord("d"), "deg")
        w.write("UNIT", 0, ord("k"), "deg/s")
        w.write("UNIT", 0, ord("r"), "rad")
        w.write("FMTU", 0, 130, f"s{roll_unit}{roll_unit}dddd", "F------")
        w.write("FMTU", 0, 131, "skk-kk-kk-", "F---------")
    for n in range(1, 5):
        w.write("PARM", 0, f"SERVO{n}_FUNCTION", float(32 + n))
    w.write("PARM", 0, "SERVO5_FUNCTION", 0.0)
    w.write("PARM", 0, "MOT_PWM_MIN", 1100.0)
    w.write("PARM", 0, "MOT_PWM_MAX", 1900.0)
    for t in T_US[::25]:  # 10 Hz, as ArduCopter SITL logs ATT and RATE by default
        r, p = _roll_pitch(t * 1e-6)
        w.write("ATT", int(t), 0.0, math.degrees(r), 0.0, math.degrees(p), 0.0, 350.0)
        w.write("RATE", int(t), 10.0, 9.0, 0.02, -20.0, -19.0, -0.03, 5.0, 4.0, 0.01)
        w.write("RCOU", int(t), 1100, 1500, 1900, 1300, 1000, 0, 0, 0)
    return w.save(path)


@pytest.mark.parametrize("units", [True, False], ids=["with FMTU units", "without (older logs)"])
def test_an_ardupilot_dataflash_log_is_read_into_named_signals_in_si_units(tmp_path, units):
    log = read_firmware_log(_ap_log(tmp_path / "00000001.BIN", units=units))
    assert log.firmware == "ardupilot"
    att = log.get("rpy_rad")
    r, p = _roll_pitch(att.t_boot_s)
    assert_allclose(att.values[:, 0], r, atol=1e-6)  # degrees in the log
    assert_allclose(att.values[:, 1], p, atol=1e-6)
    assert_allclose(att.values[:, 2], math.radians(-10.0), atol=1e-6)  # 350 deg heading -> -10 deg
    assert_allclose(log.get("rate_sp_frd_rad_s").values[0], np.radians((10.0, -20.0, 5.0)), rtol=1e-6)
    assert_allclose(log.get("rate_frd_rad_s").values[0], np.radians((9.0, -19.0, 4.0)), rtol=1e-6)
    assert_allclose(log.get("torque_sp_norm").values[0], (0.02, -0.03, 0.01), rtol=1e-6)
    m = log.get("motor_norm")  # SERVO1..4 are motors 1..4 (functions 33..36); MOT_PWM 1100..1900
    assert m.labels == ("motor 1", "motor 2", "motor 3", "motor 4")
    assert_allclose(m.values[0], (0.0, 0.5, 1.0, 0.25))
    assert log.params["MOT_PWM_MIN"] == 1100.0


def test_a_dataflash_field_in_another_unit_than_ardupilot_logs_it_is_refused_by_name(tmp_path):
    with pytest.raises(FirmwareLogError, match=r"ATT\.Roll is logged in 'rad'"):
        read_firmware_log(_ap_log(tmp_path / "x.BIN", roll_unit="r"))


def test_files_that_are_not_firmware_logs_are_refused_by_name(tmp_path):
    (tmp_path / "a.ulg").write_bytes(b"not a ulog at all, just text")
    with pytest.raises(FirmwareLogError, match="a.ulg: not a readable ULog"):
        read_firmware_log(tmp_path / "a.ulg")
    (tmp_path / "b.csv").write_text("t,x\n")
    with pytest.raises(FirmwareLogError, match="expected .ulg for PX4 or .BIN for ArduPilot"):
        read_firmware_log(tmp_path / "b.csv")
    with pytest.raises(FirmwareLogError, match="no such file"):
        read_firmware_log(tmp_path / "missing.BIN")


def test_the_firmware_log_is_found_beside_a_sitl_flight_folder(tmp_path):
    (tmp_path / "flight").mkdir()
    assert find_firmware_log(tmp_path / "flight") is None
    (tmp_path / "firmware_log").mkdir()
    _px4_log(tmp_path / "firmware_log" / "12_00_00.ulg")
    (tmp_path / "firmware_log" / "notes.txt").write_text("x")
    assert find_firmware_log(tmp_path / "flight") == tmp_path / "firmware_log" / "12_00_00.ulg"


def test_the_clock_offset_is_measured_against_the_companions_attitude(tmp_path):
    log = read_firmware_log(_px4_log(tmp_path / "a.ulg"))
    # the companion's rows: the same attitude, stamped 23 ms later than the firmware's clock
    t = np.arange(1.0, 5.0, 0.004)
    r, p = _roll_pitch(t - 0.023)
    a = align_clocks(t, r, p, log)
    assert a.determined
    assert a.offset_s == pytest.approx(0.023, abs=0.0015)
    assert a.rms_rad < 0.1 * a.rms_at_zero_rad
    flat = align_clocks(t, np.zeros_like(t), np.zeros_like(t), read_firmware_log(_ap_log(tmp_path / "f.BIN")))
    assert not flat.determined and "does not depend on the offset" in flat.reason
    # a firmware attitude that never moved cannot pin an offset, and says so
    w = ULogWriter()
    w.topic("vehicle_attitude", [("float[4]", "q")])
    for tu in T_US:
        w.write("vehicle_attitude", int(tu), 1.0, 0.0, 0.0, 0.0)
    still = align_clocks(t, r, p, read_firmware_log(w.save(tmp_path / "still.ulg")))
    assert not still.determined and "less than 2 mrad" in still.reason and still.offset_s == 0.0
