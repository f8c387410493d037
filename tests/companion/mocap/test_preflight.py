"""The mocap preflight's judgements of the firmware's parameters and estimator status, on values
as each firmware reports them."""

from types import SimpleNamespace

import pytest

from companion.mocap.preflight import estimator_check, parameter_check

PX4_OK = {"EKF2_EV_CTRL": 11.0, "EKF2_HGT_REF": 3.0, "EKF2_EV_DELAY": 10.0, "EKF2_GPS_CTRL": 0.0}
AP_OK = {"VISO_TYPE": 1.0, "EK3_SRC1_POSXY": 6.0, "EK3_SRC1_POSZ": 6.0, "EK3_SRC1_YAW": 6.0, "VISO_DELAY_MS": 10.0}


def test_the_shipped_settings_pass_and_say_where_the_heading_comes_from():
    px4 = parameter_check("px4", PX4_OK)
    assert px4.ok and "yaw from the lab" in px4.detail and "EKF2_EV_DELAY 10 ms" in px4.detail
    ap = parameter_check("ardupilot", AP_OK)
    assert ap.ok and "heading from the lab" in ap.detail
    compass = parameter_check("ardupilot", {**AP_OK, "EK3_SRC1_YAW": 1.0})
    assert compass.ok and "EK3_SRC1_YAW 1" in compass.detail


@pytest.mark.parametrize("dialect, change, named", [
    ("px4", {"EKF2_EV_CTRL": 8.0}, "EKF2_EV_CTRL 8 (want bits 0 and 1"),
    ("px4", {"EKF2_EV_CTRL": 1.0}, "EKF2_EV_CTRL 1"),
    ("px4", {"EKF2_HGT_REF": 1.0}, "EKF2_HGT_REF 1 (want 3: vision)"),
    ("ardupilot", {"VISO_TYPE": 0.0}, "VISO_TYPE 0 (want 1: MAVLink)"),
    ("ardupilot", {"EK3_SRC1_POSXY": 3.0}, "EK3_SRC1_POSXY 3 (want 6: ExternalNav)"),
    ("ardupilot", {"EK3_SRC1_POSZ": 1.0}, "EK3_SRC1_POSZ 1 (want 6"),
])
def test_a_firmware_not_set_for_the_lab_fails_naming_the_parameter(dialect, change, named):
    base = PX4_OK if dialect == "px4" else AP_OK
    c = parameter_check(dialect, {**base, **change})
    assert not c.ok and named in c.detail


def test_a_parameter_that_could_not_be_read_fails():
    c = parameter_check("px4", {**PX4_OK, "EKF2_HGT_REF": None})
    assert not c.ok and c.detail == "could not read EKF2_HGT_REF"


@pytest.mark.parametrize("dialect, flags, ratio, ok, said", [
    # PX4 on the ground with the lab (measured: 0x1af): at rest sets 128, aiding sets 256
    ("px4", 0x1af, 0.01, True, "flags 0x1af"),
    ("px4", 0x1a7, 0.1, False, "no relative horizontal position"),
    ("px4", 0x0af, 0.1, False, "no horizontal aiding (flag 256 clear)"),
    ("px4", 0x1af, 1.5, False, "innovation test ratio 1.50 >= 1"),
    ("ardupilot", 0x33f, 0.02, True, "pos_horiz_variance 0.02"),  # and the predicted positions
    ("ardupilot", 0x0af, 0.02, False, "constant-position mode (flag 128): not aiding"),
])
def test_the_estimators_own_status(dialect, flags, ratio, ok, said):
    field = "pos_horiz_ratio" if dialect == "px4" else "pos_horiz_variance"
    c = estimator_check(dialect, SimpleNamespace(flags=flags, **{field: ratio}))
    assert c.ok is ok and said in c.detail


def test_no_status_message_fails_naming_it():
    assert estimator_check("ardupilot", None).detail == "no EKF_STATUS_REPORT from the firmware"
