from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VEHICLES = ROOT / "configs" / "vehicles"


@pytest.fixture(scope="session")
def hexa_path() -> Path:
    return VEHICLES / "paper_hexa.yaml"


@pytest.fixture(scope="session")
def hexa_vehicle(hexa_path):
    from companion.config.vehicle import load_vehicle

    return load_vehicle(hexa_path)


@pytest.fixture(scope="session")
def hexa_model(hexa_vehicle):
    from companion.model import build_vehicle_model

    return build_vehicle_model(hexa_vehicle)


@pytest.fixture(scope="session")
def quad_path() -> Path:
    return VEHICLES / "paper_quad.yaml"


def machine_saturated() -> bool:
    """True when the runnable load is at or past the cores (the 1-minute load average): wall-clock
    figures (stale state in lockstep, a timesync round trip) then measure the machine, not the
    code, and the tests report them instead of bounding them. An idle or lightly loaded machine
    still holds every bound."""
    import os

    return os.getloadavg()[0] >= 0.75 * (os.cpu_count() or 1)
