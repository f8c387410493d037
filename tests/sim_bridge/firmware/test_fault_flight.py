"""The real-flight fault specs (``sim-bridge firmware-flight --fault``) and what a fault run
measures from a truth log, without the firmware."""

import asyncio

import numpy as np
import pytest

from sim_bridge.firmware.fault_flight import FaultRun, FirmwareFault
from sim_bridge.firmware.pilot import ModeChange, Pilot


@pytest.mark.parametrize(("text", "want"), [
    ("kill", FirmwareFault("kill")),
    ("hang:8:2.5", FirmwareFault("hang", 8.0, 2.5)),
    ("pilot:6", FirmwareFault("pilot", 6.0)),
    ("param:2:SIM_BAT_DRAIN=10,SIM_BAT_MIN_PCT=0",
     FirmwareFault("param", 2.0, params=(("SIM_BAT_DRAIN", 10.0), ("SIM_BAT_MIN_PCT", 0.0)))),
])
def test_fault_specs_parse(text, want):
    assert FirmwareFault.parse(text) == want


@pytest.mark.parametrize(("text", "why"), [
    ("explode:3", "kind must be one of"), ("kill:soon", "in seconds"), ("hang:8:2:1", "T and D > 0"),
    ("kill:-1", "T and D > 0"), ("param:2:SIM_BAT_DRAIN", "NAME=VALUE"), ("param:2:A=x", "NAME=VALUE"),
])
def test_bad_fault_specs_are_named(text, why):
    with pytest.raises(ValueError, match=why):
        FirmwareFault.parse(text)


def test_the_drift_runs_from_the_fault_to_the_disarm(tmp_path):
    """Max horizontal distance from the position at the fault, over the armed rows after it,
    against an independent loop over the same synthetic truth log."""
    t = np.arange(0.0, 20.0, 0.01)
    x, y = 0.05 * t**1.5, -0.02 * t
    armed = (t < 15.0).astype(int)
    lines = ["t_act_mono_s,x_ned_m,y_ned_m,armed"] + [f"{a},{b},{c},{d}" for a, b, c, d in zip(t, x, y, armed)]
    (tmp_path / "truth.csv").write_text("\n".join(lines) + "\n")
    pilot = Pilot("px4", "udpout:127.0.0.1:1", 1)
    run = FaultRun(FirmwareFault("kill", 8.0), "px4", pilot, 1.0, lambda _: None)
    run.rec.t_fault_mono_s = 5.0
    run._measure(tmp_path)
    k0 = int(np.searchsorted(t, 5.0))
    want = max(((x[k] - x[k0]) ** 2 + (y[k] - y[k0]) ** 2) ** 0.5 for k in range(k0, len(t)) if armed[k])
    assert run.rec.drift_max_m == pytest.approx(want, abs=1e-4)


def test_mode_changes_are_kept_relative_to_the_fault():
    pilot = Pilot("arducopter", "tcp:127.0.0.1:1", 1)
    pilot.modes = [ModeChange(9.0, "GUIDED_NOGPS", True), ModeChange(12.5, "LAND", True)]
    pilot.armed = False

    class Done:  # a companion that had already ended
        returncode = 0

        async def wait(self):
            return 0

    run = FaultRun(FirmwareFault("airborne"), "arducopter", pilot, 1.0, lambda _: None)
    run.rec.t_fault_mono_s = 10.0
    run.held_off.set()
    run.fault = FirmwareFault("airborne", hold_s=0.01)
    asyncio.run(run.run(Done()))
    assert run.rec.modes == [(-1.0, "GUIDED_NOGPS", True), (2.5, "LAND", True)]
    assert run.rec.disarmed and run.rec.error is None
