"""Messages (firmware/src/protocol/msg.c): every wire format against its layout written out
with Python's struct from msg.h's table, every field checked, every truncation refused,
and parse -> pack is the identity on whatever parses (hypothesis)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from helpers.protocol import OK, pack, parse
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.binding import ffi, lib

V = 1  # MSG_VERSION, from the header's text
INVALID = lib.FW_ERR_INVALID_ARG


def band_record_bytes(rng: np.random.Generator, fs_mhz: int = 333333, nfft: int = 8192) -> bytes:
    """A packed bands record made by the kernels' own packer (bands.c), for the paper's bands."""
    cfg = ffi.new("struct bands_config *")
    cfg.count, cfg.sample_rate_mhz = 2, fs_mhz
    for i, fc in enumerate((17000, 90000)):
        cfg.centre_mhz[i], cfg.width_mhz[i] = fc, 10000
    plan = ffi.new("struct bands_plan *")
    assert lib.bands_plan_init(plan, cfg, nfft) == OK
    spectrum = ffi.new("int16_t[]", rng.integers(-20000, 20000, nfft + 2).astype(np.int16).tolist())
    rec = ffi.new("struct bands_record *")
    assert lib.bands_select_q15(plan, spectrum, -3, rec) == OK
    buf = ffi.new("uint8_t[]", lib.BANDS_PACKED_MAX_BYTES)
    n = ffi.new("uint32_t *")
    assert lib.bands_record_pack(rec, buf, lib.BANDS_PACKED_MAX_BYTES, n) == OK
    return bytes(ffi.buffer(buf, n[0]))


BANDS = band_record_bytes(np.random.default_rng(3))


def test_the_band_record_at_333_hz_is_the_size_design_md_states():
    assert len(BANDS) == 1981
    m = pack(lib.MSG_TYPE_BAND_RECORD, start_us=1, x_mm=1, y_mm=2, record_seq=3, bands=BANDS,
             bands_len=len(BANDS))
    assert len(m) == 2001 and len(m) <= lib.FRAG_MESSAGE_MAX_BYTES


# Each case: (type, fields, the expected bytes written out from msg.h's table).
CASES = {
    "heartbeat": (lib.MSG_TYPE_HEARTBEAT,
                  dict(seq=0xA1B2C3D4, state=3, battery_percent=87, records_held=513),
                  struct.pack("<BBIBBH", V, 1, 0xA1B2C3D4, 3, 87, 513)),
    "position request": (lib.MSG_TYPE_POSITION_REQUEST, dict(seq=0xBEEF),
                         struct.pack("<BBH", V, 2, 0xBEEF)),
    "position reply": (lib.MSG_TYPE_POSITION_REPLY,
                       dict(robot_id=9, seq=77, x_mm=-1234, y_mm=32767, heading_cdeg=-17999,
                            fix_us=123456789012),
                       struct.pack("<BBBHiihQ", V, 3, 9, 77, -1234, 32767, -17999, 123456789012)),
    "time beacon": (lib.MSG_TYPE_TIME_BEACON, dict(swarm_us=(1 << 40) + 5, seq=65535),
                    struct.pack("<BBQH", V, 4, (1 << 40) + 5, 65535)),
    "sample": (lib.MSG_TYPE_SAMPLE,
               dict(sample_index=4242, start_us=(1 << 48) - 1, x_mm=-500, y_mm=32767, exp=-20,
                    modes=4, mant=[32767, -32768, 1, -1]),
               struct.pack("<BBH", V, 6, 4242) + ((1 << 48) - 1).to_bytes(6, "little")
               + struct.pack("<hhbB4h", -500, 32767, -20, 4, 32767, -32768, 1, -1)),
    "sample M=2": (lib.MSG_TYPE_SAMPLE,
                   dict(sample_index=1, start_us=15_000_000, x_mm=10, y_mm=20, exp=3, modes=2,
                        mant=[100, -200]),
                   struct.pack("<BBH", V, 6, 1) + (15_000_000).to_bytes(6, "little")
                   + struct.pack("<hhbB2h", 10, 20, 3, 2, 100, -200)),
    "nack": (lib.MSG_TYPE_NACK,
             dict(target_sender=4, target_message_id=200, count=78,
                  missing=[0x01, 0, 0, 0, 0, 0, 0, 0, 0, 0x20]),
             struct.pack("<BBBBB", V, 7, 4, 200, 78) + bytes([1, 0, 0, 0, 0, 0, 0, 0, 0, 0x20])),
    "map bitmap": (lib.MSG_TYPE_DETECTION_MAP,
                   dict(cells_x=100, cells_y=100, first_cell=9990, cell_count=10, encoding=0,
                        data=bytes([0x81, 0x02]), data_len=2),
                   struct.pack("<BBHHIHBB", V, 8, 100, 100, 9990, 10, 0, 0) + bytes([0x81, 0x02])),
    "map runs": (lib.MSG_TYPE_DETECTION_MAP,
                 dict(cells_x=100, cells_y=100, first_cell=0, cell_count=10000, encoding=1,
                      data=struct.pack("<4H", 0, 3, 9990, 7), data_len=8),
                 struct.pack("<BBHHIHBB", V, 8, 100, 100, 0, 10000, 1, 0)
                 + struct.pack("<4H", 0, 3, 9990, 7)),
    "band record": (lib.MSG_TYPE_BAND_RECORD,
                    dict(start_us=30_000_123, x_mm=250, y_mm=-20, record_seq=2, bands=BANDS,
                         bands_len=len(BANDS)),
                    struct.pack("<BBQiiH", V, 5, 30_000_123, 250, -20, 2) + BANDS),
}


@pytest.mark.parametrize("case", CASES.values(), ids=CASES.keys())
def test_pack_writes_the_documented_layout_and_parse_reads_it_back(case):
    type_, fields, wire = case
    assert pack(type_, **fields) == wire
    rc, m = parse(wire)
    assert rc == OK and m.type == type_
    assert pack(type_, **_fields_of(m)) == wire


def _fields_of(parsed) -> dict:
    """The parsed struct's fields as pack() keyword arguments."""
    member = {1: "heartbeat", 2: "position_request", 3: "position_reply", 4: "time_beacon",
              5: "band_record", 6: "sample", 7: "nack", 8: "detection_map"}[parsed.type]
    target = getattr(parsed.msg.u, member)
    out = {}
    for name, _ in ffi.typeof(target).fields:
        value = getattr(target, name)
        if name == "bands":
            out[name] = bytes(ffi.buffer(value, target.bands_len))
        elif name == "data":
            out[name] = bytes(ffi.buffer(value, target.data_len))
        elif name in ("mant", "missing"):
            out[name] = list(value)
        else:
            out[name] = value
    return out


def test_the_sizes_in_the_header():
    sizes = {lib.MSG_TYPE_HEARTBEAT: lib.MSG_HEARTBEAT_BYTES,
             lib.MSG_TYPE_POSITION_REQUEST: lib.MSG_POSITION_REQUEST_BYTES,
             lib.MSG_TYPE_POSITION_REPLY: lib.MSG_POSITION_REPLY_BYTES,
             lib.MSG_TYPE_TIME_BEACON: lib.MSG_TIME_BEACON_BYTES}
    for type_, fields, wire in CASES.values():
        if type_ in sizes:
            assert len(wire) == sizes[type_]
    # everything but band record and map fits one fragment (32 - 6 header - 2 CRC)
    assert lib.MSG_SINGLE_MAX_BYTES == 24
    for name in ("heartbeat", "position request", "position reply", "time beacon", "sample", "nack"):
        assert len(CASES[name][2]) <= 24, name


@pytest.mark.parametrize("case", CASES.values(), ids=CASES.keys())
def test_every_truncation_and_extension_is_refused(case):
    _, _, wire = case
    for n in range(len(wire)):
        assert parse(wire[:n])[0] != OK, n
    for extra in (b"\0", b"\0\0", b"\xff" * 4):
        assert parse(wire + extra)[0] == INVALID


def test_version_and_type_are_checked():
    wire = CASES["heartbeat"][2]
    assert parse(bytes([2]) + wire[1:])[0] == INVALID
    assert parse(bytes([0]) + wire[1:])[0] == INVALID
    for t in (0, 9, 15, 16, 200):
        assert parse(bytes([V, t]) + wire[2:])[0] == lib.FW_ERR_NOT_SUPPORTED
    t = ffi.new("uint8_t *")
    assert lib.msg_type_get(wire, len(wire), t) == OK and t[0] == 1
    assert lib.msg_type_get(wire, 1, t) == INVALID
    m = ffi.new("struct msg *")
    m.type = 9
    buf = ffi.new("uint8_t[64]")
    n = ffi.new("uint16_t *")
    assert lib.msg_pack(m, buf, 64, n) == lib.FW_ERR_NOT_SUPPORTED


BAD_FIELDS = {
    "battery 101": (lib.MSG_TYPE_HEARTBEAT, dict(battery_percent=101)),
    "heading 18000": (lib.MSG_TYPE_POSITION_REPLY, dict(heading_cdeg=18000)),
    "heading -18001": (lib.MSG_TYPE_POSITION_REPLY, dict(heading_cdeg=-18001)),
    # msg.h: |x_mm|, |y_mm| <= MSG_POSITION_MM_MAX; x_mm * 1000 must fit an int32 (um)
    "position x 32768": (lib.MSG_TYPE_POSITION_REPLY, dict(x_mm=32768)),
    "position x -32768": (lib.MSG_TYPE_POSITION_REPLY, dict(x_mm=-32768)),
    "position y 3000000": (lib.MSG_TYPE_POSITION_REPLY, dict(y_mm=3_000_000)),
    "position y int32 min": (lib.MSG_TYPE_POSITION_REPLY, dict(y_mm=-2**31)),
    "sample 0 modes": (lib.MSG_TYPE_SAMPLE, dict(modes=0)),
    "sample 5 modes": (lib.MSG_TYPE_SAMPLE, dict(modes=5)),
    "sample start 2^48": (lib.MSG_TYPE_SAMPLE, dict(modes=1, start_us=1 << 48)),
    "nack count 0": (lib.MSG_TYPE_NACK, dict(count=0, missing=[1])),
    "nack count 82": (lib.MSG_TYPE_NACK, dict(count=82, missing=[1])),
    "nack nothing missing": (lib.MSG_TYPE_NACK, dict(count=8, missing=[0])),
    "nack bit past count": (lib.MSG_TYPE_NACK, dict(count=3, missing=[0x09])),
    "map empty grid": (lib.MSG_TYPE_DETECTION_MAP,
                       dict(cells_x=0, cells_y=5, cell_count=1, data=b"\1", data_len=1)),
    "map past grid": (lib.MSG_TYPE_DETECTION_MAP,
                      dict(cells_x=4, cells_y=4, first_cell=10, cell_count=7, data=b"\1",
                           data_len=1)),
    "map bitmap tail": (lib.MSG_TYPE_DETECTION_MAP,
                        dict(cells_x=4, cells_y=4, cell_count=4, data=b"\x10", data_len=1)),
    "map bitmap length": (lib.MSG_TYPE_DETECTION_MAP,
                          dict(cells_x=4, cells_y=4, cell_count=9, data=b"\1", data_len=1)),
    "map encoding 2": (lib.MSG_TYPE_DETECTION_MAP,
                       dict(cells_x=4, cells_y=4, cell_count=8, encoding=2, data=b"\1",
                            data_len=1)),
    "map runs sum": (lib.MSG_TYPE_DETECTION_MAP,
                     dict(cells_x=4, cells_y=4, cell_count=16, encoding=1,
                          data=struct.pack("<2H", 5, 10), data_len=4)),
    "map zero run": (lib.MSG_TYPE_DETECTION_MAP,
                     dict(cells_x=4, cells_y=4, cell_count=16, encoding=1,
                          data=struct.pack("<3H", 6, 0, 10), data_len=6)),
    "map too many cells": (lib.MSG_TYPE_DETECTION_MAP,
                           dict(cells_x=200, cells_y=200, cell_count=16001, encoding=1,
                                data=struct.pack("<H", 16001), data_len=2)),
    "band record bad bands": (lib.MSG_TYPE_BAND_RECORD,
                              dict(bands=BANDS[:-1], bands_len=len(BANDS) - 1)),
}


@pytest.mark.parametrize("case", BAD_FIELDS.values(), ids=BAD_FIELDS.keys())
def test_a_field_out_of_range_is_refused_by_pack_and_by_parse(case):
    type_, fields = case
    with pytest.raises(ValueError):
        pack(type_, **fields)
    # the same bytes forged on the wire: take a valid message of the type and write the field
    base = dict(next(c for c in CASES.values() if c[0] == type_)[1])
    base.update(fields)
    wire = _forge(type_, base)
    if wire is not None:
        assert parse(wire)[0] == INVALID


def _forge(type_: int, f: dict) -> bytes | None:
    """The layout of msg.h written by hand, without any check."""
    if type_ == lib.MSG_TYPE_HEARTBEAT:
        return struct.pack("<BBIBBH", V, 1, f["seq"], f["state"], f["battery_percent"],
                           f["records_held"])
    if type_ == lib.MSG_TYPE_POSITION_REPLY:
        return struct.pack("<BBBHiihQ", V, 3, f["robot_id"], f["seq"], f["x_mm"], f["y_mm"],
                           f["heading_cdeg"], f["fix_us"])
    if type_ == lib.MSG_TYPE_SAMPLE:
        modes = f["modes"]
        if f["start_us"] >= 1 << 48:
            return None  # six bytes cannot carry it: only pack can be asked
        mant = (list(f["mant"]) + [0] * 8)[:modes]
        return (struct.pack("<BBH", V, 6, f["sample_index"]) + f["start_us"].to_bytes(6, "little")
                + struct.pack(f"<hhbB{modes}h", f["x_mm"], f["y_mm"], f["exp"], modes, *mant))
    if type_ == lib.MSG_TYPE_NACK:
        count = f["count"]
        mask = bytes((list(f["missing"]) + [0] * 11)[:max(1, (count + 7) // 8)])
        return struct.pack("<BBBBB", V, 7, f["target_sender"], f["target_message_id"], count) + mask
    if type_ == lib.MSG_TYPE_DETECTION_MAP:
        return struct.pack("<BBHHIHBB", V, 8, f["cells_x"], f["cells_y"], f.get("first_cell", 0),
                           f["cell_count"], f.get("encoding", 0), 0) + f["data"][:f["data_len"]]
    if type_ == lib.MSG_TYPE_BAND_RECORD:
        return struct.pack("<BBQiiH", V, 5, f["start_us"], f["x_mm"], f["y_mm"],
                           f["record_seq"]) + f["bands"]
    raise AssertionError(type_)


@pytest.mark.parametrize("x_mm, y_mm", [(32767, -32767), (-32767, 32767), (0, 0)])
def test_a_position_reply_at_the_bound_is_taken_and_its_micrometres_fit_an_int32(x_mm, y_mm):
    assert lib.MSG_POSITION_MM_MAX == 32767
    rc, parsed = parse(pack(lib.MSG_TYPE_POSITION_REPLY, robot_id=0, seq=1, x_mm=x_mm,
                            y_mm=y_mm, heading_cdeg=0, fix_us=0))
    r = parsed.u.position_reply
    assert rc == OK and (r.x_mm, r.y_mm) == (x_mm, y_mm)
    assert all(-2**31 <= v * 1000 < 2**31 for v in (r.x_mm, r.y_mm))


def test_the_reserved_byte_of_a_map_must_be_zero():
    wire = bytearray(CASES["map bitmap"][2])
    wire[13] = 1
    assert parse(bytes(wire))[0] == INVALID


def test_pack_refuses_a_small_buffer_and_null():
    m = ffi.new("struct msg *")
    m.type = lib.MSG_TYPE_POSITION_REPLY
    buf = ffi.new("uint8_t[64]")
    n = ffi.new("uint16_t *")
    assert lib.msg_pack(m, buf, 22, n) == lib.FW_ERR_NO_MEMORY
    assert lib.msg_pack(m, buf, 23, n) == OK and n[0] == 23
    assert lib.msg_pack(ffi.NULL, buf, 64, n) == INVALID
    assert lib.msg_parse(ffi.NULL, 4, m) == INVALID
    assert lib.msg_parse(buf, 23, ffi.NULL) == INVALID


def test_a_band_record_packed_in_place_is_not_copied():
    buf = ffi.new("uint8_t[]", lib.MSG_MAX_BYTES)
    off = lib.MSG_BAND_RECORD_PREFIX_BYTES
    ffi.memmove(buf + off, BANDS, len(BANDS))
    m = ffi.new("struct msg *")
    m.type = lib.MSG_TYPE_BAND_RECORD
    r = m.u.band_record
    r.start_us, r.x_mm, r.y_mm, r.record_seq = 7, 8, 9, 10
    r.bands, r.bands_len = buf + off, len(BANDS)
    n = ffi.new("uint16_t *")
    assert lib.msg_pack(m, buf, lib.MSG_MAX_BYTES, n) == OK
    assert bytes(ffi.buffer(buf, n[0])) == struct.pack("<BBQiiH", V, 5, 7, 8, 9, 10) + BANDS


def _unpack_ok(data: bytes) -> bool:
    rec = ffi.new("struct bands_record *")
    return lib.bands_record_unpack(data, len(data), rec) == OK


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_the_bands_check_accepts_exactly_what_bands_record_unpack_accepts(data):
    raw = bytearray(BANDS)
    for _ in range(data.draw(st.integers(0, 4))):
        i = data.draw(st.integers(0, 12))  # the header and band headers
        raw[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(raw)))
    mutated = bytes(raw[:cut] if data.draw(st.booleans()) else raw)
    mine = lib.msg_bands_check(mutated, len(mutated)) == OK
    assert mine == _unpack_ok(mutated)


@settings(max_examples=2000, deadline=None)
@given(st.binary(max_size=40), st.integers(1, 8))
def test_parse_never_accepts_what_it_cannot_pack_back(body, type_):
    """Random bytes with a valid header: whatever parses packs back to the same bytes."""
    wire = bytes([V, type_]) + body
    rc, m = parse(wire)
    assert rc in (OK, INVALID)
    if rc == OK:
        assert pack(type_, **_fields_of(m)) == wire
    else:
        assert bytes(ffi.buffer(ffi.cast("uint8_t *", m.msg), ffi.sizeof("struct msg"))) == bytes(
            ffi.sizeof("struct msg"))  # zeroed on failure


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 10), st.integers(1, 10), st.data())
def test_random_valid_maps_roundtrip(cx, cy, data):
    cells = cx * cy
    first = data.draw(st.integers(0, cells - 1))
    count = data.draw(st.integers(1, cells - first))
    flags = data.draw(st.lists(st.booleans(), min_size=count, max_size=count))
    bitmap = bytearray((count + 7) // 8)
    for i, f in enumerate(flags):
        if f:
            bitmap[i // 8] |= 1 << (i % 8)
    runs, current, n = [], False, 0
    for f in flags:
        if f != current:
            runs.append(n)
            current, n = f, 0
        n += 1
    runs.append(n)
    for enc, payload in ((0, bytes(bitmap)), (1, struct.pack(f"<{len(runs)}H", *runs))):
        wire = pack(lib.MSG_TYPE_DETECTION_MAP, cells_x=cx, cells_y=cy, first_cell=first,
                    cell_count=count, encoding=enc, data=payload, data_len=len(payload))
        rc, m = parse(wire)
        assert rc == OK and m.u.detection_map.cell_count == count
