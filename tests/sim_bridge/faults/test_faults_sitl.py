"""Faults flown in SITL: the bridge and the companion as two processes (scripts/sitl_flight),
lockstep, realistic sensors, real UDP and a pty, the 14 s mission. Each required behaviour of
the fault matrix is asserted on the truth log and the companion's flight record. The three
flights run in parallel once per module."""

import asyncio
import json
import os
import random
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from aerial_common.signing import write_signing_key  # noqa: E402
from aerial_common.vehicle import load_vehicle  # noqa: E402
from companion.flight_log import read_flight_log  # noqa: E402
from companion.link_service import WAKE_MARGIN_S  # noqa: E402
from scripts.fault_matrix import _read_csv, analyse, fault_start_s, fly  # noqa: E402
from sim_bridge.autopilot.bridge import BridgeConfig, SimBridge  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
PERIOD_MS = 4.0
SCHED_MS = 8.0  # allowance for the OS waking the companion late on a loaded 2-core machine
#: name -> (fault file, companion options, bridge options). The outage flies with COM_OF_LOSS_T
#: at 0.3 s (docs/faults.md's advice): PX4's default 1 s flies the last rate setpoint open loop for a
#: second, 2.6 m off with the arm swinging (scripts/faults shows both).
FLIGHTS = {"outage": ("mavlink_outage", "", "--param COM_OF_LOSS_T=0.3"), "silent": ("dxl_silent", "", ""),
           "nan": (None, "--drill nn_nan:8", ""), "signed": (None, "", "--signing-key-file {key}"),
           "silent_land": ("dxl_silent", "", ""), "stall": ("mavlink_stall", "", ""),
           "serial_signed": (None, "", "--signing-key-file {key}")}

pytestmark = pytest.mark.sitl


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    base = tmp_path_factory.mktemp("faults")
    key = base / "mavlink.key"
    write_signing_key(key)
    # the companion's config with the same key file: a whole flight over a signed link
    signed_cfg = base / "sitl_px4_signed.yaml"
    text = (ROOT / "configs/companion/sitl_px4.yaml").read_text().replace("../", str(ROOT / "configs") + "/")
    signed_cfg.write_text(text.replace("signing_key_file: null", f"signing_key_file: {key}"))

    # and one with on_arm_fault: land (the onboard configs' choice)
    land_cfg = base / "sitl_px4_land.yaml"
    land_cfg.write_text(text.replace("on_arm_fault: continue", "on_arm_fault: land"))
    configs = {"signed": signed_cfg, "silent_land": land_cfg, "serial_signed": signed_cfg}

    def one(item):
        name, (fault, args, bridge_args) = item
        out = base / name
        env = {"COMPANION_CONFIG": str(configs[name])} if name in configs else None
        if name.startswith("serial"):  # MAVLink over a pty null-modem pair at 921600 baud
            env = dict(env or {}, LINK="serial", BAUD="921600")
        fly(name, fault, args, out, 22000 + random.randrange(15000), bridge_args=bridge_args.format(key=key),
            env_extra=env)
        return name, out

    items = list(FLIGHTS.items())
    first = dict([one(items[0])])  # the outage alone: its detection time is a wall-clock figure
    with ThreadPoolExecutor(2) as ex:  # the rest two at a time (four processes on CI's two cores)
        return first | dict(ex.map(one, items[1:]))


def _meta(out: Path) -> dict:
    return json.loads((out / "flight/flight.json").read_text())


def test_outage_detected_within_three_periods_failsafe_taken_control_not_retaken(flights):
    out = flights["outage"]
    meta = _meta(out)
    t_fault = fault_start_s("mavlink_outage")
    r = analyse("mavlink_outage", out, t_fault, "stale")
    assert r["outcome"] == "failsafe", meta["outcome"]
    # the companion's deadline is 3 periods after the last state less the selector's 1 ms
    # resolution and 0.5 ms for the scheduler; the OS may wake it later when SITL flights share 2 cores (before the margin:
    # 13 ms measured with a soak beside it, 16.8 ms with a soak, a fault matrix and this suite)
    assert r["detect_ms"] is not None and r["detect_ms"] <= 3 * PERIOD_MS + SCHED_MS, r
    _, since_ms, deadline_ms, rate = next(d for d in meta["stale_detections"] if d[0] >= t_fault - 0.01)
    # the deadline is 3 of the autopilot's periods: 12 ms of wall time at its real-time pace, longer
    # in wall time when the loaded bridge ran slower (its clock rate, measured by the companion)
    assert deadline_ms == pytest.approx(3 * PERIOD_MS / rate - WAKE_MARGIN_S * 1e3, abs=0.02)
    assert deadline_ms <= since_ms <= deadline_ms + SCHED_MS  # declared at the deadline, not before
    assert r["records_lost"] == 0
    # nothing was computed after the state went stale: the companion's last cycle is before it
    log, _ = read_flight_log(out / "flight/flight_log.parquet")
    assert log["t_ap_s"][-1] < t_fault + 1e-3
    # the autopilot's failsafe flies from the offboard-loss timeout on, and keeps flying after
    # the link came back (12 s): the companion did not re-take control
    tr = _read_csv(out / "truth.csv")
    after = tr["t_s"] > t_fault + 0.5
    assert after.any() and set(tr["mode"][after]) <= {"POSCTL", "AUTO.LAND", "AUTO.LOITER"}, set(tr["mode"][after])
    assert (tr["t_s"] > 12.5).any() and not (tr["mode"][tr["t_s"] > 12.5] == "OFFBOARD").any()
    assert r["max_pos_err_m"] < 0.5  # position hold after the loss


def test_a_100_ms_stall_is_ridden_through_without_a_command_spike(flights):
    """0.1 s without MAVLink either way (what a stalled companion computer looks like to the
    autopilot): the companion resumes on the first fresh state with one cycle spanning the gap.
    Before its filters were stable across a long step, that cycle asked for 25 N m of roll
    torque (1.8 N m the seconds before) on the PX4 quad."""
    out = flights["stall"]
    meta = _meta(out)
    t_fault = fault_start_s("mavlink_stall")
    assert meta["outcome"] == "landed and disarmed", meta["outcome"]
    assert not any(e.startswith(("controller fault", "link lost")) for _, e in meta["safety_events"])
    log, _ = read_flight_log(out / "flight/flight_log.parquet")
    t = log["t_ap_s"]
    gap = np.diff(t)
    k = int(np.argmax(gap))
    assert 0.09 <= gap[k] <= 0.12 and abs(t[k] - t_fault) < 0.01, (gap[k], t[k])  # the stall was flown
    tau = np.abs(np.stack([log[f"tau_{a}_nm"] for a in "xyz"], axis=1))
    before = tau[(t > t[k] - 3.0) & (t <= t[k])].max(axis=0)
    after = tau[(t > t[k]) & (t < t[k] + 0.5)].max(axis=0)
    assert np.all(after <= 1.5 * before + 0.05), (after, before)
    r = analyse("mavlink_stall", out, t_fault, None)
    assert r["max_pos_err_m"] < 0.05, r
    assert r["records_lost"] == 0


def test_a_whole_flight_over_a_signed_serial_link(flights):
    """The onboard link end to end. MAVLink 2, signed both ways, over a serial device
    pair at 921600 baud (two ptys joined like a UART null-modem, with its wire time), as a
    flight controller's TELEM port: the short mission flown, nothing rejected, the loop at its
    rate. The round trip is reported beside the UDP flight's (docs/sitl_bridge.md)."""
    out = flights["serial_signed"]
    meta = _meta(out)
    assert meta["outcome"] == "landed and disarmed", meta["events"][-5:]
    link = meta["counters"]["mavlink"]
    assert link["signing_rejects"] == 0 and link["bad_data"] == 0 and link["received"] > 10_000, link
    assert meta["loop_rate_hz_mean"] > 245.0, meta["loop_rate_hz_mean"]
    assert meta["timesync"]["samples"] > 5
    pair = (out / "serial_pair.txt").read_text()
    assert "at 921600 baud" in pair, pair
    stats = json.loads(pair.splitlines()[-1].partition("serial pair: ")[2])
    assert stats["dropped_bytes"] == 0 and stats["bytes_a_to_b"] > 100_000 and stats["bytes_b_to_a"] > 100_000, stats
    r = analyse("serial", out, None, None)
    assert r["max_pos_err_m"] < 0.05, r
    assert r["records_lost"] == 0


def test_arm_bus_failure_freezes_the_arm_drops_the_feedforward_and_holds_position(flights):
    out = flights["silent"]
    meta = _meta(out)
    t_fault = fault_start_s("dxl_silent")
    r = analyse("dxl_silent", out, t_fault, "arm fault")
    assert meta["outcome"] == "landed and disarmed"
    assert r["detect_ms"] is not None and r["detect_ms"] < 100, r  # 3 failed cycles
    assert any("arm frozen" in e and "annb -> annb_frozen" in e for _, e in meta["safety_events"])
    log, _ = read_flight_log(out / "flight/flight_log.parquet")
    late = log["t_ap_s"] > t_fault + 0.1
    assert set(log["controller"][late]) == {"annb_frozen"}
    # the joints the controller uses are frozen at the last good reading
    assert np.ptp(log["q1_rad"][late]) == 0.0
    # bounded: 10 cm with the arm stopped mid-swing (1.2 cm measured with the frozen pose's static
    # coupling; 0.50 m and a mission abort without it at the attitude learning rates real firmware takes)
    assert r["max_pos_err_m"] < 0.1, r
    assert r["records_lost"] == 0


def test_arm_fault_lands_when_so_configured(flights):
    out = flights["silent_land"]
    meta = _meta(out)
    t_fault = fault_start_s("dxl_silent")
    assert meta["outcome"] == "mission aborted (arm fault); landed and disarmed", meta["outcome"]
    ev = [(t, e) for t, e in meta["safety_events"]]
    t_arm = next(t for t, e in ev if e.startswith("arm fault"))
    t_land = next(t for t, e in ev if e == "landing: arm fault")
    assert t_fault <= t_arm <= t_land < t_fault + 0.2  # lands at once, not at the mission's end
    assert meta["mission_end_autopilot_s"] < meta["mission_start_autopilot_s"] + 14.0 - 1.0
    tr = _read_csv(out / "truth.csv")
    assert tr["z_ned_m"][-1] > -0.05 and tr["armed"][-1] == 0  # on the ground, disarmed


def test_nan_in_the_network_falls_back_to_pid_and_keeps_flying(flights):
    out = flights["nan"]
    meta = _meta(out)
    t0 = meta["mission_start_autopilot_s"]
    r = analyse("nn_nan (drill)", out, None, "controller fault")
    assert meta["outcome"] == "landed and disarmed"
    ev = [e for _, e in meta["safety_events"] if e.startswith("controller fault")]
    assert len(ev) == 1 and "NN weights" in ev[0] and "'pid'" in ev[0]
    assert r["detect_ms"] is not None and r["detect_ms"] <= PERIOD_MS + 0.5  # the same cycle
    log, _ = read_flight_log(out / "flight/flight_log.parquet")
    assert set(log["controller"][log["t_mission_s"] > 8.01]) == {"pid"}
    # before the drill: ANNB. Beside two CPU hogs with two flights in parallel the bridge serving
    # the arm's pty once went unanswered for three cycles (fast sync read, DxlTimeout) at 7.7 s, and
    # the arm-fault rule switched to ANNB's frozen-arm twin as designed; then the drill hit that
    # twin. Its own rule is held here: the twin only after a recorded arm fault, never PID
    before = (log["t_mission_s"] > 1.0) & (log["t_mission_s"] < 7.99)
    arm_faults = [t for t, e in meta["safety_events"] if e.startswith("arm fault")]
    if not arm_faults:
        assert set(log["controller"][before]) == {"annb"}
    else:
        t_arm = arm_faults[0] - t0  # mission time of the arm fault
        assert set(log["controller"][before & (log["t_mission_s"] < t_arm)]) == {"annb"}
        assert set(log["controller"][before & (log["t_mission_s"] > t_arm + 0.01)]) <= {"annb_frozen"}
    finite = np.isfinite(np.stack([log[c] for c in ("thrust_norm", "p_sp_rad_s", "q_sp_rad_s", "r_sp_rad_s")]))
    assert finite.all()  # no setpoint carried the NaN
    assert r["max_pos_err_m"] < 0.5, r  # PID from a fresh memory mid-swing (0.37 m measured; RMSE ~0.1 m)
    assert r["records_lost"] == 0
    assert t0 is not None


def test_a_whole_flight_over_a_signed_link(flights):
    out = flights["signed"]
    meta = _meta(out)
    assert meta["outcome"] == "landed and disarmed", meta["outcome"]
    assert any(e.startswith("MAVLink signing on (key ") for e in meta["events"])
    assert meta["counters"]["mavlink"]["signing_rejects"] == 0
    bridge = (out / "bridge.txt").read_text()
    assert "signed (key " in bridge and " 0 signing rejects" in bridge
    key_hex = (out.parent / "mavlink.key").read_text().strip()
    for f in ("fly.txt", "bridge.txt", "flight/flight.json", "flight/flight_log.parquet"):
        data = (out / f).read_bytes()
        assert key_hex.encode() not in data and bytes.fromhex(key_hex) not in data and key_hex[:16].encode() not in data


def test_weights_stay_within_their_bound_under_every_fault(flights):
    for name, out in flights.items():
        ratio = _meta(out)["nn_weight_bound_ratio_max"]
        assert ratio <= 1.0 + 1e-9, (name, ratio)


# ---------------------------------------------------------------- signing and trust
def _client(port: int, sysid: int, key: bytes | None, compid: int = 190):
    c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=compid)
    if key is not None:
        from aerial_common.signing import enable_signing

        enable_signing(c.mav, key, link_id=sysid % 256)
    return c


async def _hello(c, timeout=3.0) -> None:
    """udpin sends only to a peer it has heard: read until the bridge's telemetry arrives
    (a client without the key reads it as BAD_DATA, which is enough)."""
    t0 = time.monotonic()
    while not c.clients:
        assert time.monotonic() - t0 < timeout, "no telemetry from the bridge"
        c.recv_msg()
        await asyncio.sleep(0.005)


async def _acks(c, cmd: int, timeout=1.5) -> list:
    t0, out = time.monotonic(), []
    while time.monotonic() - t0 < timeout:
        m = c.recv_match(type="COMMAND_ACK", blocking=False)
        if m is not None and m.command == cmd:
            out.append(m.result)
            if out:
                break
        await asyncio.sleep(0.005)
    return out


@pytest.mark.asyncio
async def test_signed_bridge_rejects_unsigned_wrong_key_and_untrusted_arming(tmp_path):
    key = write_signing_key(tmp_path / "k")
    ports = [random.randint(20000, 40000) + i for i in range(4)]
    cfg = BridgeConfig(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"),
                       mavlink_urls=tuple(f"udpout:127.0.0.1:{p}" for p in ports),
                       signing_key=key, trusted_systems=(255,))
    good, untrusted = _client(ports[0], 255, key), _client(ports[1], 77, key)
    unsigned, wrong = _client(ports[2], 255, None, 191), _client(ports[3], 255, os.urandom(32), 192)
    async with SimBridge(cfg) as br:
        stop = asyncio.Event()
        task = asyncio.create_task(br.run(stop=stop))
        try:
            for c in (good, untrusted, unsigned, wrong):
                await _hello(c)
            arm = 400
            untrusted.mav.command_long_send(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0)
            assert await _acks(untrusted, arm) == [2]  # MAV_RESULT_DENIED
            assert br.autopilot.counters["commands_untrusted"] == 1 and not br.autopilot.armed
            for c in (unsigned, wrong):
                c.mav.command_long_send(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0)
                c.mav.set_attitude_target_send(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.9)
            await asyncio.sleep(0.3)
            assert not br.autopilot.armed and br.autopilot.counters["setpoints"] == 0
            assert br.stats.signing_rejects >= 4  # 2 x (command, setpoint), plus their heartbeats
            good.mav.command_long_send(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0)
            assert await _acks(good, arm) == [0]  # ACCEPTED
            assert br.autopilot.armed
            # the bridge's own telemetry is signed
            n0 = good.mav.signing.goodsig_count
            for _ in range(200):
                good.recv_msg()
                await asyncio.sleep(0.005)
            assert good.mav.signing.goodsig_count > n0  # the keyed client verifies the telemetry
        finally:
            stop.set()
            await task
            for c in (good, untrusted, unsigned, wrong):
                c.close()


@pytest.mark.asyncio
async def test_setpoints_from_another_component_are_not_obeyed():
    port = random.randint(20000, 40000)
    cfg = BridgeConfig(load_vehicle(ROOT / "configs/vehicles/paper_hexa.yaml"),
                       mavlink_urls=(f"udpout:127.0.0.1:{port}",))
    owner = _client(port, 1, None, 191)
    async with SimBridge(cfg) as br:
        stop = asyncio.Event()
        task = asyncio.create_task(br.run(stop=stop))
        try:
            await _hello(owner)
            for _ in range(20):
                owner.mav.set_attitude_target_send(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.3)
                await asyncio.sleep(0.01)
            # the same socket, another component id: an intruder on the companion's link
            owner.mav.srcComponent = 25
            for _ in range(10):
                owner.mav.set_attitude_target_send(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 1.0)
                await asyncio.sleep(0.01)
            await asyncio.sleep(0.1)
            assert br.autopilot.counters["setpoints_foreign"] == 10
            assert br.autopilot.setpoint.thrust_norm == pytest.approx(0.3)
        finally:
            stop.set()
            await task
            owner.close()
