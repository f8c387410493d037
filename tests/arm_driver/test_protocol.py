"""Protocol 2.0 codec and stream parser: worked examples of the reference and properties."""

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from arm_driver import protocol as P

h = bytes.fromhex

EXAMPLES = [
    (lambda: P.ping(1), "FF FF FD 00 01 03 00 01 19 4E"),
    (lambda: P.encode_status(1, 0, h("06 04 26")), "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"),
    (lambda: P.read(1, 132, 4), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
    (lambda: P.encode_status(1, 0, h("A6 00 00 00")), "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"),
    (lambda: P.write(1, 64, b"\x01"), "FF FF FD 00 01 06 00 03 40 00 01 DB 66"),
    (lambda: P.encode_status(1, 0), "FF FF FD 00 01 04 00 55 00 A1 0C"),
    (lambda: P.sync_read(126, 10, [11, 12, 13, 14]), "FF FF FD 00 FE 0B 00 82 7E 00 0A 00 0B 0C 0D 0E E6 E0"),
    (lambda: P.sync_read(126, 10, [11, 12, 13, 14], fast=True),
     "FF FF FD 00 FE 0B 00 8A 7E 00 0A 00 0B 0C 0D 0E E5 53"),
    (lambda: P.write(1, 0x74, h("00 FF FF FD")), "FF FF FD 00 01 0A 00 03 74 00 00 FF FF FD FD 2F CD"),
]


@pytest.mark.parametrize("build,expected", EXAMPLES)
def test_worked_examples(build, expected):
    assert build() == h(expected)


def test_crc_check_value_and_table():
    assert P.crc16(b"123456789") == 0xFEE8
    assert P.CRC_TABLE[:3] == (0x0000, 0x8005, 0x800F)


def test_parser_decodes_examples_and_unstuffs():
    pkts = P.StreamParser().feed(b"".join(h(e) for _, e in EXAMPLES))
    assert len(pkts) == len(EXAMPLES)
    assert pkts[3].params == h("A6 00 00 00") and pkts[3].error.code == P.StatusError.NONE
    assert pkts[-1].params == h("74 00 00 FF FF FD")  # stuffing removed


def test_error_byte_and_hardware_bits():
    e = P.ErrorByte.decode(0x87)
    assert e.alert and e.code == P.StatusError.ACCESS
    assert P.HardwareError(0x24) == P.HardwareError.OVERLOAD | P.HardwareError.OVERHEATING


def test_fast_sync_status_layout():
    entries = [(11, 0, bytes(range(10))), (12, 0x80, bytes(range(10, 20)))]
    raw = P.encode_fast_sync_status(entries)
    assert len(raw) == 8 + 2 * (10 + 4)  # reference: 8 + N (len + 4)
    # the embedded CRC after the first servo is the running CRC of the packet so far
    first_end = 8 + 12
    assert raw[first_end : first_end + 2] == P.crc16(raw[:first_end]).to_bytes(2, "little")
    (pkt,) = P.StreamParser().feed(raw)
    dec = P.decode_fast_sync_status(pkt, 10)
    assert [(d.dxl_id, d.error.alert, d.data) for d in dec] == [
        (11, False, bytes(range(10))), (12, True, bytes(range(10, 20)))]


ids = st.integers(0, 252)
payloads = st.binary(max_size=60)


def any_packet():
    return st.one_of(
        st.builds(lambda i, p: P.encode_instruction(i, P.Instruction.WRITE, p), ids, payloads),
        st.builds(lambda i, e, p: P.encode_status(i, e, p), ids, st.integers(0, 255), payloads),
    )


@settings(max_examples=300, deadline=None)
@given(ids, payloads, st.integers(0, 255))
def test_roundtrip_random_packets(dxl_id, params, err):
    (a,) = P.StreamParser().feed(P.encode_instruction(dxl_id, P.Instruction.WRITE, params))
    assert (a.dxl_id, a.instruction, a.params) == (dxl_id, P.Instruction.WRITE, params)
    (b,) = P.StreamParser().feed(P.encode_status(dxl_id, err, params))
    assert (b.dxl_id, b.params, b.error.code, b.error.alert) == (
        dxl_id, params, P.ErrorByte.decode(err).code, bool(err & 0x80))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(any_packet(), st.binary(max_size=30)), min_size=1, max_size=6),
       st.integers(1, 17))
def test_garbage_between_packets_never_breaks_sync(items, chunk):
    # Garbage must not itself contain a header (it would be a packet attempt, not garbage).
    for _, g in items:
        assume(P.HEADER[:3] not in g)
    stream = b"".join(g + p for p, g in items)
    parser = P.StreamParser()
    got = []
    for k in range(0, len(stream), chunk):  # fed in arbitrary chunks
        got += parser.feed(stream[k : k + chunk])
    assert [g.raw for g in got] == [p for p, _ in items]


@settings(max_examples=400, deadline=None)
@given(any_packet(), st.data())
def test_any_single_corrupted_byte_is_rejected(pkt, data):
    k = data.draw(st.integers(0, len(pkt) - 1))
    flip = data.draw(st.integers(1, 255))
    bad = bytearray(pkt)
    bad[k] ^= flip
    parser = P.StreamParser()
    got = parser.feed(bytes(bad)) + parser.feed(P.ping(1))  # a good packet after it
    # never mis-parsed: the only packet out is the good one that followed
    assert [g.raw for g in got] == [P.ping(1)]
    assert sum(parser.rejects.values()) > 0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_never_raise(data):
    parser = P.StreamParser()
    for pkt in parser.feed(data):
        assert P.crc16(pkt.raw[:-2]) == int.from_bytes(pkt.raw[-2:], "little")
    parser.flush()
    assert parser.pending_bytes == 0


def test_truncated_packet_followed_by_good_one_is_counted_truncated():
    good = P.encode_status(12, 0, bytes(10))
    cut = P.encode_status(11, 0, bytes(10))[:-5]
    parser = P.StreamParser()
    got = parser.feed(cut + good)
    assert [g.dxl_id for g in got] == [12]
    assert parser.rejects[P.Reject.TRUNCATED] == 1


def test_bad_length_rejected():
    parser = P.StreamParser(max_len=64)
    raw = P.HEADER + bytes((1, 0xFF, 0x7F, 0x55))
    assert parser.feed(raw + P.ping(3))[0].dxl_id == 3
    assert parser.rejects[P.Reject.BAD_LENGTH] == 1
