"""Virtual Dynamixel bus: answers Protocol 2.0 instruction packets for a set of virtual
servos, with fault injection. Pure: ``handle(packet)`` returns the reply bytes; the pty server
(:mod:`sim_bridge.dxl.pty_server`) moves them."""

from __future__ import annotations

import random
from collections.abc import Iterable
from dataclasses import dataclass, field

from arm_driver import protocol as P
from arm_driver.protocol import Instruction as I
from sim_bridge.dxl.servo import VirtualServo


@dataclass
class DxlFaults:
    """Fault injection, set by tests or the bridge's fault schedule."""

    drop_next_replies: int = 0  # swallow the next N status packets
    corrupt_next_replies: int = 0  # flip a CRC byte of the next N status packets
    extra_delay_s: float = 0.0  # added to every reply's return delay
    vanished_ids: set[int] = field(default_factory=set)  # servos that no longer answer
    missed_replies_left: dict[int, int] = field(default_factory=dict)  # id -> replies it withholds
    oversize_next_replies: int = 0  # append junk params (declared length grows) to N replies
    drop_percent: float = 0.0  # each status packet is swallowed with this probability (%)
    corrupt_percent: float = 0.0  # each status packet gets a bad CRC with this probability (%)
    rng: random.Random = field(default_factory=lambda: random.Random(0))


@dataclass
class BusCounters:
    instructions: int = 0
    replies: int = 0
    dropped: int = 0
    corrupted: int = 0
    bad_instructions: int = 0


class VirtualDxlBus:
    def __init__(self, servos: Iterable[VirtualServo]):
        self.servos: dict[int, VirtualServo] = {s.dxl_id: s for s in servos}
        self.faults = DxlFaults()
        self.counters = BusCounters()
        self.time_s = 0.0

    @staticmethod
    def open_manipulator_x(ids=(11, 12, 13, 14, 15)) -> VirtualDxlBus:
        bus = VirtualDxlBus(VirtualServo(i) for i in ids)
        for i in ids:
            bus.servos[i].preset("baud_rate", 3)  # OpenMANIPULATOR-X runs at 1 Mbps
        if 15 in bus.servos:
            bus.servos[15].preset("operating_mode", 5)  # gripper: current-based position
        return bus

    def advance_to(self, t_s: float) -> None:
        dt = t_s - self.time_s
        if dt > 0:
            for s in self.servos.values():
                s.advance(dt)
            self.time_s = t_s

    def _alive(self, dxl_id: int, *, replies: bool = True) -> VirtualServo | None:
        """The servo, if it takes this instruction; ``replies`` False for the writes that
        are never answered (sync and bulk write), which a count of missed replies skips."""
        if dxl_id in self.faults.vanished_ids:
            return None
        left = self.faults.missed_replies_left.get(dxl_id, 0)
        if replies and left > 0 and dxl_id in self.servos:
            self.faults.missed_replies_left[dxl_id] = left - 1
            return None
        return self.servos.get(dxl_id)

    def return_delay_s(self, dxl_id: int) -> float:
        s = self.servos.get(dxl_id)
        base = 2e-6 * s.get("return_delay_time") if s is not None else 0.0
        return base + self.faults.extra_delay_s

    def _status(self, s: VirtualServo, err: int, params: bytes = b"", *, is_ping=False) -> list[bytes]:
        level = s.get("status_return_level")
        if not is_ping and level == 0:
            return []
        return [P.encode_status(s.dxl_id, err, params)]

    def _apply_faults(self, replies: list[bytes]) -> list[bytes]:
        out = []
        f = self.faults
        for r in replies:
            if f.drop_next_replies > 0 or (f.drop_percent and f.rng.random() * 100 < f.drop_percent):
                f.drop_next_replies = max(0, f.drop_next_replies - 1)
                self.counters.dropped += 1
                continue
            if self.faults.oversize_next_replies > 0:
                self.faults.oversize_next_replies -= 1
                body = r[7:-2] + bytes(300)
                r = P.frame(r[4], body, do_stuff=False)
            if f.corrupt_next_replies > 0 or (f.corrupt_percent and f.rng.random() * 100 < f.corrupt_percent):
                f.corrupt_next_replies = max(0, f.corrupt_next_replies - 1)
                self.counters.corrupted += 1
                r = r[:-1] + bytes(((r[-1] ^ 0x5A),))
            out.append(r)
        self.counters.replies += len(out)
        return out

    def handle(self, pkt: P.Packet) -> list[bytes]:
        """Reply bytes (possibly several packets) for one instruction packet."""
        if pkt.is_status:
            return []  # another device's reply on the shared bus
        self.counters.instructions += 1
        try:
            replies = self._dispatch(pkt)
        except (IndexError, ValueError):
            self.counters.bad_instructions += 1
            s = self._alive(pkt.dxl_id)
            replies = [] if s is None else [P.encode_status(s.dxl_id, P.StatusError.DATA_LENGTH)]
        return self._apply_faults(replies)

    def _dispatch(self, pkt: P.Packet) -> list[bytes]:
        p, instr, dxl_id = pkt.params, pkt.instruction, pkt.dxl_id
        broadcast = dxl_id == P.BROADCAST_ID
        if instr == I.PING:
            targets = sorted(self.servos) if broadcast else [dxl_id]
            out = []
            for i in targets:
                s = self._alive(i)
                if s is not None:
                    params = P.le(s.get("model_number"), 2) + bytes((s.get("firmware_version"),))
                    out += self._status(s, s.error_flags, params, is_ping=True)
            return out
        if instr in (I.SYNC_READ, I.FAST_SYNC_READ):
            addr, length, ids = P.from_le(p[0:2]), P.from_le(p[2:4]), list(p[4:])
            if not ids:
                raise ValueError("sync read without IDs")
            entries = []
            for i in ids:
                s = self._alive(i)
                if s is None:
                    continue
                err, data = s.read(addr, length)
                entries.append((i, err, data))
            if instr == I.SYNC_READ:
                return [P.encode_status(i, err, data) for i, err, data in entries]
            return [P.encode_fast_sync_status(entries)] if entries else []
        if instr in (I.BULK_READ, I.FAST_BULK_READ):
            out = []
            for k in range(0, len(p), 5):
                i, addr, length = p[k], P.from_le(p[k + 1 : k + 3]), P.from_le(p[k + 3 : k + 5])
                s = self._alive(i)
                if s is not None:
                    err, data = s.read(addr, length)
                    out.append(P.encode_status(i, err, data))
            return out
        if instr == I.SYNC_WRITE:
            addr, length = P.from_le(p[0:2]), P.from_le(p[2:4])
            step = 1 + length
            if length == 0 or (len(p) - 4) % step:
                raise ValueError("sync write length mismatch")
            for k in range(4, len(p), step):
                s = self._alive(p[k], replies=False)
                if s is not None:
                    s.write(addr, p[k + 1 : k + step])
            return []
        if instr == I.BULK_WRITE:
            k = 0
            while k < len(p):
                i, addr, length = p[k], P.from_le(p[k + 1 : k + 3]), P.from_le(p[k + 3 : k + 5])
                s = self._alive(i, replies=False)
                if s is not None:
                    s.write(addr, p[k + 5 : k + 5 + length])
                k += 5 + length
            return []
        if instr == I.ACTION:
            targets = sorted(self.servos) if broadcast else [dxl_id]
            out = []
            for i in targets:
                s = self._alive(i)
                if s is not None and s.pending_reg_write is not None:
                    err = s.write(*s.pending_reg_write)
                    s.pending_reg_write = None
                    if not broadcast:
                        out += self._status(s, err)
            return out
        s = self._alive(dxl_id)
        if s is None:
            return []
        if instr == I.READ:
            err, data = s.read(P.from_le(p[0:2]), P.from_le(p[2:4]))
            return self._status(s, err, data)
        if instr == I.WRITE:
            return [] if s.get("status_return_level") < 2 else self._status(s, s.write(P.from_le(p[0:2]), p[2:]))
        if instr == I.REG_WRITE:
            s.pending_reg_write = (P.from_le(p[0:2]), bytes(p[2:]))
            return self._status(s, s.error_flags)
        if instr == I.REBOOT:
            s.reboot()
            return self._status(s, 0)
        if instr == I.CLEAR:
            return self._status(s, s.error_flags)
        return self._status(s, P.StatusError.INSTRUCTION | s.error_flags)
