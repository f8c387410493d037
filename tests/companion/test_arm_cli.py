"""`companion arm check` against `sim-bridge dxl`, two real processes on a pty."""

import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.sitl


@pytest.mark.parametrize("delay_us,verdict,rc", [(0, "PASS", 0), (500, "FAIL", 1)])
def test_arm_check(tmp_path, delay_us, verdict, rc):
    link = tmp_path / "omx"
    srv = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "dxl", "--pty", str(link),
                            "--return-delay-us", str(delay_us)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        while not link.is_symlink() and time.monotonic() < deadline:
            time.sleep(0.05)
        r = subprocess.run([sys.executable, "-m", "companion.cli", "arm", "check", "--port",
                            str(link), "--seconds", "0.3"], capture_output=True, text=True,
                           timeout=60)
    finally:
        srv.send_signal(signal.SIGINT)
        srv.communicate(timeout=10)
    assert r.returncode == rc, r.stdout + r.stderr
    assert f"startup checks: {verdict}" in r.stdout
    assert "joint-state reads:" in r.stdout and " Hz;" in r.stdout
    if verdict == "FAIL":
        assert "return_delay" in r.stdout and "500 us" in r.stdout


def test_arm_check_missing_port(tmp_path):
    r = subprocess.run([sys.executable, "-m", "companion.cli", "arm", "check", "--port",
                        str(tmp_path / "nope")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "cannot open serial port" in r.stdout
