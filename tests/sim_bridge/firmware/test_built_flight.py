"""Real firmware flying a vehicle the companion does not know: the plant flies the workshop build
(configs/builds/paper_*_workshop.yaml: mass, inertia, centroid, rotor spread, motor speed and
lag, drag, battery sag, arm links off their file), the firmware's parameters and the companion
keep the nominal file. ANNB must hold within twice the README's figure for its row and beat the
companion's PID on the same build.

The binaries are found through ``FIRMWARE_DIR`` or the shared folder beside the project; where
they are absent every test here skips with a message saying so."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim_bridge.firmware.flight import FlightSpec, _plant_args
from sim_bridge.firmware.sitl import FirmwareError
from tests.sim_bridge.firmware.test_real_firmware import ROOT, _fly

#: the README's built-vehicle rows (short paper mission, workshop build, annb_stiff, X / Y RMSE,
#: m, the worst of the three flights scripts/build_table flies for them): bounded at twice these
README_BUILT_XY_M = {"px4": (0.0067, 0.0072), "arducopter": (0.0043, 0.0016)}
VEHICLE = {"px4": "paper_quad.yaml", "arducopter": "paper_hexa.yaml"}


def _xy(out: Path, controller: str) -> tuple[float, float]:
    m = json.loads((out / "flight/results.json").read_text())["controllers"][controller]["metrics"]["arm_motion"]
    return m["x"]["rmse"], m["y"]["rmse"]


def _fly_built(tmp_path: Path, fw: str, controller: str, instance: int, speed: float) -> tuple[float, float]:
    frame = VEHICLE[fw].removesuffix(".yaml")
    build = ROOT / f"configs/builds/{frame}_workshop.yaml"
    out, flight = _fly(tmp_path, fw, VEHICLE[fw], controller, instance=instance, speed=speed,
                       extra=("--build", str(build)))
    text = "\n".join(flight["events"])
    assert flight["outcome"] == "landed and disarmed" and "mission aborted" not in text, text
    phys = (out / "physics.txt").read_text()
    assert f"built vehicle {build.stem}" in phys, phys[:400]  # the plant flew the build, not the file
    return _xy(out, controller)


@pytest.mark.sitl
@pytest.mark.firmware
@pytest.mark.parametrize("fw,instance", [("px4", 5), ("arducopter", 5)])
def test_annb_holds_a_built_vehicle_and_beats_the_pid_on_it(tmp_path, fw, instance):
    # ANNB at half speed (as the other real-firmware flights: a loaded machine starves the loop
    # at real time); the PID, ten times further off, only has to be beaten: real time
    annb = _fly_built(tmp_path / "annb_stiff", fw, "annb_stiff", instance, speed=0.5)
    bound = README_BUILT_XY_M[fw]
    assert annb[0] <= 2 * bound[0] and annb[1] <= 2 * bound[1], (annb, bound)
    pid = _fly_built(tmp_path / "pid", fw, "pid", instance, speed=1.0)
    assert annb[0] < pid[0] and annb[1] < pid[1], (annb, pid)


def test_a_build_of_another_vehicle_is_refused_before_anything_starts(tmp_path):
    spec = FlightSpec("px4", ROOT / "configs/vehicles/paper_hexa.yaml", "annb", ROOT / "configs/missions/paper_sim_short.yaml",
                      tmp_path / "out", tmp_path, build=ROOT / "configs/builds/paper_quad_workshop.yaml")
    with pytest.raises(FirmwareError, match="is a build of .*paper_quad.yaml, not of the flight's vehicle"):
        _plant_args(spec)
    ok = FlightSpec("px4", ROOT / "configs/vehicles/paper_quad.yaml", "annb", ROOT / "configs/missions/paper_sim_short.yaml",
                    tmp_path / "out", tmp_path, build=ROOT / "configs/builds/paper_quad_workshop_grasp.yaml")
    assert _plant_args(ok) == ["--build", str(ok.build), "--faults-start", "signal"]
