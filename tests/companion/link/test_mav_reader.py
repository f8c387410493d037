"""The companion's MAVLink reader over a real UDP socket on 127.0.0.1: it files every message
of a datagram that carries several, keeps only the autopilot's, counts the gaps in the
autopilot's sequence numbers, and ends when the link closes."""

import asyncio
import os
import random
import socket

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.link.mav import MavLink  # noqa: E402
from tests.companion.link.messages import FrameSink  # noqa: E402

pytestmark = pytest.mark.asyncio


async def test_reader_files_every_message_and_counts_sequence_gaps():
    port = random.randint(41000, 44000)
    ap_buf, other_buf = FrameSink(), FrameSink()
    ap = mavlink.MAVLink(ap_buf, srcSystem=1, srcComponent=1)
    other = mavlink.MAVLink(other_buf, srcSystem=7, srcComponent=1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    seen = []
    async with MavLink(f"udpin:127.0.0.1:{port}", target_system=1) as link:
        link.add_listener(lambda m, t: seen.append((m.get_type(), m.get_seq())))
        for k in range(10):
            ap.attitude_quaternion_send(k, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        other.heartbeat_send(6, 8, 0, 0, 4)
        ap.seq = (ap.seq + 3) % 256  # three messages the autopilot "sent" that never arrive
        ap.heartbeat_send(2, 12, 0, 0, 4)
        # the first five in one datagram, the rest one per datagram, and a foreign system's
        tx.sendto(b"".join(ap_buf.parts[:5]), ("127.0.0.1", port))
        for part in ap_buf.parts[5:]:
            tx.sendto(part, ("127.0.0.1", port))
        tx.sendto(other_buf.parts[0], ("127.0.0.1", port))
        for _ in range(200):
            if len(seen) == 11 and link.stats.foreign == 1:
                break
            await asyncio.sleep(0.01)
        assert [t for t, _ in seen] == ["ATTITUDE_QUATERNION"] * 10 + ["HEARTBEAT"]
        assert [s for _, s in seen] == list(range(10)) + [13]
        assert link.stats.received == 11 and link.stats.foreign == 1 and link.stats.lost == 3
        assert link.latest["ATTITUDE_QUATERNION"][1].time_boot_ms == 9
    tx.close()


async def test_reader_task_ends_when_the_link_closes():
    """Closing the link cancels its reader while it waits on the socket; it must end (a
    cancellation swallowed inside the wait once hung the companion after landing)."""
    port = random.randint(44001, 46000)
    link = MavLink(f"udpin:127.0.0.1:{port}", target_system=1)
    await link.__aenter__()
    await asyncio.sleep(0.05)
    reader = link._tasks[0]
    await asyncio.wait_for(link.__aexit__(None, None, None), 5.0)
    assert reader.done()


async def test_reader_with_accept_ids_files_only_those_and_still_counts_every_gap():
    """The flight's link files only the messages it reads (``accept_ids``): the rest are
    skipped by their headers, unparsed, but their sequence numbers still count, so the losses
    are those of the whole stream. A torn frame is noise, and the frame after it is found."""
    port = random.randint(44001, 47000)
    buf = FrameSink()
    ap = mavlink.MAVLink(buf, srcSystem=1, srcComponent=1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    seen = []
    want = frozenset((mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_HEARTBEAT))
    async with MavLink(f"udpin:127.0.0.1:{port}", target_system=1, accept_ids=want) as link:
        link.add_listener(lambda m, t: seen.append((m.get_type(), m.get_seq())))
        for k in range(6):  # seq 0-11: a filed message, then one the companion does not read
            ap.attitude_quaternion_send(k, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            ap.attitude_send(k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        ap.seq = (ap.seq + 2) % 256  # seq 12, 13 never arrive
        ap.vfr_hud_send(0.0, 0.0, 0, 0, 0.0, 0.0)  # seq 14, skipped
        ap.heartbeat_send(2, 12, 0, 0, 4)  # seq 15
        tx.sendto(b"".join(buf.parts[:12]), ("127.0.0.1", port))
        tx.sendto(buf.parts[12] + buf.parts[13], ("127.0.0.1", port))
        torn = buf.parts[0][:-3]  # a frame cut short, then a whole one
        ap.attitude_quaternion_send(99, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # seq 16
        tx.sendto(torn + buf.parts[14], ("127.0.0.1", port))
        for _ in range(200):
            if len(seen) >= 8:
                break
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.05)
        kinds = [t for t, _ in seen]
        assert kinds[:7] == ["ATTITUDE_QUATERNION"] * 6 + ["HEARTBEAT"]
        assert [s for _, s in seen[:7]] == [0, 2, 4, 6, 8, 10, 15]
        assert link.stats.skipped == 7  # six ATTITUDE and one VFR_HUD, never decoded
        assert "ATTITUDE" not in link.latest and "VFR_HUD" not in link.latest
        # the torn frame is noise (its checksum fails over the bytes it claims); the search goes
        # on past its start and finds the whole frame after it
        assert link.latest["ATTITUDE_QUATERNION"][1].time_boot_ms == 99
        assert link.stats.bad_data >= 1 and link.stats.lost == 2
    tx.close()
