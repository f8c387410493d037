"""The null-modem pty pair: bytes cross intact both ways through pyserial as a UART user opens
them, no sooner than the wire's 8N1 time at the set baud, and the paths go away on exit."""

import asyncio
import os

import pytest
import serial

from sim_bridge.serial_pair import SerialPair, SerialPairError


async def _read_exactly(port: serial.Serial, n: int, limit_s: float = 30.0) -> bytes:
    got = b""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    while len(got) < n:
        chunk = port.read(n - len(got))  # timeout 0: what is there
        got += chunk
        if not chunk:
            assert loop.time() - t0 < limit_s, f"{len(got)} of {n} bytes"  # a hang guard only
            await asyncio.sleep(0.001)
    return got


@pytest.mark.asyncio
async def test_bytes_cross_both_ways_at_the_wire_speed(tmp_path):
    a, b = tmp_path / "fc", tmp_path / "companion"
    async with SerialPair(a, b, baud=115200) as sp:
        pa = serial.Serial(str(a), 115200, timeout=0)
        pb = serial.Serial(str(b), 115200, timeout=0)
        try:
            data = os.urandom(5760)  # 0.5 s of wire at 115200 baud, 8N1
            loop = asyncio.get_running_loop()
            t0 = loop.time()
            pa.write(data)
            assert await _read_exactly(pb, len(data)) == data
            # a lower bound: a loaded machine can only make it later
            assert loop.time() - t0 >= len(data) * 10 / 115200 - 0.01
            back = os.urandom(300)
            pb.write(back)
            assert await _read_exactly(pa, len(back)) == back
            st = sp.stats()
            assert st["bytes_a_to_b"] == len(data) and st["bytes_b_to_a"] == len(back) and st["dropped_bytes"] == 0
        finally:
            pa.close()
            pb.close()
    assert not a.exists() and not b.exists() and not a.is_symlink()


@pytest.mark.asyncio
async def test_a_path_it_cannot_make_is_named(tmp_path):
    with pytest.raises(SerialPairError, match="no_such_dir"):
        async with SerialPair(tmp_path / "no_such_dir" / "a", tmp_path / "b"):
            pass
    assert not (tmp_path / "b").exists()
    with pytest.raises(ValueError, match="baud"):
        SerialPair(tmp_path / "a", tmp_path / "b", baud=0)
