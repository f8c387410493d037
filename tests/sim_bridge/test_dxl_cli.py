"""`sim-bridge dxl` as a real process: any Dynamixel client can talk to it."""

import asyncio
import os
import signal
import subprocess
import sys
import time

import pytest

from arm_driver.bus import DynamixelBus
from arm_driver.transport import SerialTransport

pytestmark = pytest.mark.sitl


def test_dxl_serves_until_interrupted(tmp_path):
    link = tmp_path / "omx"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.cli", "dxl", "--pty", str(link), "--ids", "11,12",
         "--return-delay-us", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 20
        while not link.is_symlink() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert link.is_symlink(), proc.stderr.read() if proc.poll() is not None else "no pty"

        async def client():
            async with SerialTransport(str(link)) as tr:
                bus = DynamixelBus(tr, timeout_s=0.1, retries=1)
                assert await bus.ping(11) == (1020, 48)
                assert await bus.ping(12) == (1020, 48)
                assert (await bus.read(11, 9, 1))[0] == 0  # return delay preset to 0
                with pytest.raises(Exception, match="no reply from ID 13"):
                    await bus.ping(13)

        asyncio.run(client())
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "virtual servos [11, 12]" in out
    assert not os.path.lexists(link)  # symlink removed on exit


def test_dxl_refuses_bad_ids(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "dxl", "--pty", str(tmp_path / "x"),
                        "--ids", "11,eleven"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "--ids" in r.stdout
