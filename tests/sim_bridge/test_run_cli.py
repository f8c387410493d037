"""``sim-bridge run --param-file``: the firmware's parameter files loaded into the emulator, the
names it does not model listed, a bad line named by file and line."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "sim-bridge"), "run", "--vehicle", str(ROOT / "configs/vehicles/paper_hexa.yaml"),
                           "--dialect", "ardupilot", "--mavlink", "udpout:127.0.0.1:23998", "--duration", "0.02",
                           *args], capture_output=True, text=True, timeout=120)


def test_param_files_set_what_the_emulator_models_and_list_the_rest(tmp_path):
    f = tmp_path / "a.parm"
    f.write_text("ATC_RAT_YAW_P 0.3  # copter.parm\nEK3_POSNE_M_NSE 0.1\nSIM_AIR_DENSITY_RATIO 0.945\n")
    p = _run("--param-file", str(f))
    assert p.returncode == 0, p.stderr
    assert "parameter files: 2 set, 1 not modelled by the emulator (EK3_POSNE_M_NSE)" in p.stdout


def test_a_bad_line_or_a_value_out_of_range_is_named(tmp_path):
    f = tmp_path / "b.parm"
    f.write_text("ATC_RAT_YAW_P 0.3\nATC_RAT_YAW_I zero\n")
    p = _run("--param-file", str(f))
    assert p.returncode == 2 and f"{f}:2: ATC_RAT_YAW_I: value 'zero' is not a number" in p.stderr, p.stderr
    f.write_text("ATC_RAT_YAW_P 9.0\n")  # range 0.1-2.5
    p = _run("--param-file", str(f))
    assert p.returncode == 2 and "ATC_RAT_YAW_P" in p.stderr and "outside" in p.stderr, p.stderr
