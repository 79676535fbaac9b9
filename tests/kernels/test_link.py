"""The link layer (firmware/src/protocol/link.c): outbox, inbox, unicast retries, repetition
and NACK repair, listen before talk, bounded memory; hypothesis properties over the
idealized channel of host/radio/link_sim.py (whatever is sent whole arrives whole and equal;
malformed, truncated, duplicated, reordered and foreign packets change nothing)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from helpers.protocol import BROADCAST, OK, Link, fragments, pack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.binding import ffi, lib
from host.radio.link_sim import LinkSim

NOT_FOUND = lib.FW_ERR_NOT_FOUND
NEVER = lib.HAL_WAKE_NEVER


def heartbeat(seq: int = 1) -> bytes:
    return pack(lib.MSG_TYPE_HEARTBEAT, seq=seq, state=1, battery_percent=50, records_held=0)


def big(n: int = 500, seed: int = 0) -> bytes:
    """A detection map message of about n bytes (exactly n up to 2014 B: a random bitmap; a
    run-length map above, n rounded down to even)."""
    rng = np.random.default_rng(seed)
    k = n - lib.MSG_MAP_PREFIX_BYTES
    if 8 * k <= lib.MSG_MAP_MAX_CELLS:
        data = rng.bytes(k)
        cells = 8 * k
        return pack(lib.MSG_TYPE_DETECTION_MAP, cells_x=cells, cells_y=1, first_cell=0,
                    cell_count=cells, encoding=0, data=data, data_len=k)
    runs = rng.integers(1, 11, k // 2).astype("<u2")
    return pack(lib.MSG_TYPE_DETECTION_MAP, cells_x=200, cells_y=100, first_cell=0,
                cell_count=int(runs.sum()), encoding=1, data=runs.tobytes(), data_len=2 * len(runs))


def pump(sender: Link, receivers: list[Link], now: int, drop=lambda i, r: False,
         ack=True) -> list[tuple[int, object]]:
    """Send every packet the sender has now, delivering to receivers unless drop(i, r)."""
    sent = []
    i = 0
    while True:
        rc, pkt, _ = sender.next_packet(now)
        if rc != OK:
            return sent
        sent.append((now, pkt))
        for r in receivers:
            if not drop(i, r):
                r.receive(pkt.data, now)
        sender.tx_done(OK if ack else lib.FW_ERR_TIMEOUT, now)
        i += 1
        now += 1


# ---- configuration and memory --------------------------------------------------------------------

def test_the_link_fits_its_ram_budget():
    size = ffi.sizeof("struct link")
    print(f"\nsizeof(struct link) = {size} B, reassembler {ffi.sizeof('struct frag_reassembler')} B, "
          f"outbox entry {ffi.sizeof('struct link_out')} B")
    # one large slot of 2106 B, 6 small of 104 B, 32 history entries, 6 outbox entries
    assert size <= 4096
    assert ffi.sizeof("struct frag_reassembler") <= 2106 + 6 * 104 + 7 * 32 + 32 * 8 + 64


FIELDS = {"repair": 3, "repeat_count": 0, "nack_rounds_max": 65, "nacks_max": 0,
          "unicast_retries": 16, "backoff_exp_max": 11, "backoff_slot_us": 0,
          "reassembly_timeout_us": 999, "dup_window_us": 999, "nack_delay_us": 99,
          "nack_jitter_us": 1000001, "nack_retry_us": 999, "nack_window_us": 999,
          "floor_us": 10000001, "start_spread_us": 10000001}


@pytest.mark.parametrize("field,value", FIELDS.items(), ids=FIELDS.keys())
def test_every_config_field_is_checked(field, value):
    cfg = ffi.new("struct link_config *")
    lib.link_config_default(cfg)
    bad = ffi.new("char **")
    assert lib.link_config_check(cfg, bad) == OK and bad[0] == ffi.NULL
    setattr(cfg, field, value)
    assert lib.link_config_check(cfg, bad) == lib.FW_ERR_CONFIG
    assert ffi.string(bad[0]).decode() == field
    link = ffi.new("struct link *")
    assert lib.link_init(link, cfg, 1, 0) == lib.FW_ERR_CONFIG


def test_init_and_send_refuse_bad_arguments():
    cfg = ffi.new("struct link_config *")
    lib.link_config_default(cfg)
    link = ffi.new("struct link *")
    assert lib.link_init(link, cfg, BROADCAST, 1) == lib.FW_ERR_INVALID_ARG
    assert lib.link_send(link, 2, heartbeat(), 10, 0, ffi.NULL) == lib.FW_ERR_STATE  # not init
    a = Link(1)
    assert a.send(1, heartbeat())[0] == lib.FW_ERR_INVALID_ARG  # to itself
    assert a.send(2, b"\x02\x01" + bytes(8))[0] == lib.FW_ERR_INVALID_ARG  # wrong version
    assert a.send(2, b"\x01\x09" + bytes(8))[0] == lib.FW_ERR_NOT_SUPPORTED  # reserved type
    assert a.send(2, b"\x01")[0] == lib.FW_ERR_INVALID_ARG
    too_long = b"\x01\x08" + bytes(lib.FRAG_MESSAGE_MAX_BYTES - 1)
    assert a.send(2, too_long)[0] == lib.FW_ERR_INVALID_ARG
    assert a.tx_done(OK, 0) == lib.FW_ERR_STATE  # nothing in flight


# ---- unicast ---------------------------------------------------------------------------------------

def test_a_unicast_message_goes_with_acks_and_arrives_once():
    a, b = Link(1), Link(2)
    rc, mid = a.send(2, heartbeat(7))
    assert rc == OK and a.state(mid) == lib.LINK_MSG_QUEUED
    rc, pkt, _ = a.next_packet(100)
    assert rc == OK and pkt.dest == 2 and pkt.ack
    assert a.next_packet(100)[0] == lib.FW_ERR_STATE  # one packet in flight at a time
    assert b.receive(pkt.data, 400) == OK
    assert a.tx_done(OK, 500) == OK and a.state(mid) == lib.LINK_MSG_DONE
    assert b.take_all() == [(1, lib.MSG_TYPE_HEARTBEAT, heartbeat(7), 400)]
    assert a.next_packet(600)[0] == NOT_FOUND


def test_a_lost_ack_is_retried_and_the_copy_is_not_delivered_twice():
    a, b = Link(1, unicast_retries=2), Link(2)
    _, mid = a.send(2, heartbeat(3))
    now = 0
    rc, pkt, _ = a.next_packet(now)
    b.receive(pkt.data, now)  # the data arrived, its ack did not
    a.tx_done(lib.FW_ERR_TIMEOUT, now)
    rc, _, wake = a.next_packet(now)
    assert rc in (NOT_FOUND, lib.FW_ERR_BUSY) and now < wake <= now + 2 * 250
    rc, pkt2, _ = a.next_packet(wake)
    assert rc == OK and pkt2.data == pkt.data
    b.receive(pkt2.data, wake)
    a.tx_done(OK, wake)
    assert a.state(mid) == lib.LINK_MSG_DONE
    assert len(b.take_all()) == 1 and b.stats().frag.duplicates == 1
    assert a.stats().unicast_failures == 1 and a.stats().copies_sent == 1


def test_a_unicast_that_is_never_acked_fails_after_the_retries():
    a = Link(1, unicast_retries=3)
    _, mid = a.send(2, heartbeat())
    now, sends = 0, 0
    while a.state(mid) not in (lib.LINK_MSG_DONE, lib.LINK_MSG_FAILED):
        rc, _, wake = a.next_packet(now)
        if rc == OK:
            sends += 1
            a.tx_done(lib.FW_ERR_TIMEOUT, now)
        else:
            now = wake
    assert a.state(mid) == lib.LINK_MSG_FAILED and sends == 4
    assert a.stats().messages_failed == 1


def test_a_broadcast_the_radio_could_not_send_is_not_counted_as_sent():
    # link.h: a failed send did not put the fragment on the air: the same fragment goes again
    # after a backoff, up to unicast_retries times, then the message FAILED; never DONE.
    a, b = Link(1, unicast_retries=2, repair=lib.LINK_REPAIR_NONE), Link(2)
    _, mid = a.send(BROADCAST, big(100))
    now, sent = 0, []
    while a.state(mid) not in (lib.LINK_MSG_DONE, lib.LINK_MSG_FAILED):
        rc, pkt, wake = a.next_packet(now)
        if rc != OK:
            now = wake
            continue
        sent.append(pkt.data)
        a.tx_done(lib.FW_ERR_DEVICE, now)
    assert a.state(mid) == lib.LINK_MSG_FAILED
    assert len(sent) == 3 and len(set(sent)) == 1  # fragment 0, three times, nothing after
    assert a.stats().messages_done == 0 and a.stats().unicast_failures == 3
    for p in sent:
        b.receive(p, now)
    assert b.take_all() == []


def test_a_failure_mid_message_resends_that_fragment_and_the_message_still_arrives():
    a, b = Link(1, repair=lib.LINK_REPAIR_NONE), Link(2)
    message = big(100)
    _, mid = a.send(BROADCAST, message)
    now, fails = 0, 0
    while a.state(mid) != lib.LINK_MSG_DONE:
        rc, pkt, wake = a.next_packet(now)
        if rc != OK:
            now = wake
            continue
        if pkt.data[3] == 2 and fails == 0:  # fragment 2's send fails once
            fails += 1
            a.tx_done(lib.FW_ERR_DEVICE, now)
            continue
        b.receive(pkt.data, now)
        a.tx_done(OK, now)
        now += 1
    assert [m[2] for m in b.take_all()] == [message]


def test_abort_all_fails_every_active_message_and_frees_the_outbox():
    a = Link(1)
    ids = [a.send(BROADCAST, big(300))[1], a.send(2, heartbeat()), a.send(BROADCAST, big(200))[1]]
    ids[1] = ids[1][1]
    rc, pkt, _ = a.next_packet(0)  # the heartbeat goes first and is in flight
    assert rc == OK
    aborted = ffi.new("uint32_t *")
    assert lib.link_abort_all(a.l, aborted) == OK and aborted[0] == 3
    assert [a.state(i) for i in ids] == [lib.LINK_MSG_FAILED] * 3
    assert a.tx_done(OK, 1) == OK  # the packet in flight still ends, and changes nothing
    assert a.state(ids[1]) == lib.LINK_MSG_FAILED
    assert a.next_packet(2)[0] == NOT_FOUND
    assert a.stats().messages_failed == 3
    for _ in range(lib.LINK_OUTBOX_ENTRIES):  # every entry can be reused
        assert a.send(2, heartbeat())[0] == OK
    assert lib.link_abort(a.l, ids[0]) == NOT_FOUND
    assert lib.link_abort_all(ffi.NULL, ffi.NULL) == lib.FW_ERR_INVALID_ARG


def test_abort_ends_one_message_only():
    a = Link(1)
    _, m1 = a.send(BROADCAST, big(300))
    _, m2 = a.send(2, heartbeat())
    assert lib.link_abort(a.l, m1) == OK
    assert a.state(m1) == lib.LINK_MSG_FAILED and a.state(m2) == lib.LINK_MSG_QUEUED
    assert lib.link_abort(a.l, m1) == NOT_FOUND


def test_small_messages_are_copied_large_ones_referenced():
    a, b = Link(1), Link(2)
    small = bytearray(heartbeat(5))
    buf = ffi.new("uint8_t[]", bytes(small))
    mid = ffi.new("uint8_t *")
    assert lib.link_send(a.l, 2, buf, len(small), 0, mid) == OK
    buf[6] ^= 0xFF  # the caller reuses its buffer at once: the copy went out
    large = big(300)
    lbuf = ffi.new("uint8_t[]", large)
    assert lib.link_send(a.l, 2, lbuf, len(large), 0, mid) == OK
    assert a.state(mid[0]) == lib.LINK_MSG_QUEUED  # the buffer must stay valid
    pump(a, [b], 0)
    assert a.state(mid[0]) == lib.LINK_MSG_DONE  # now it may be reused
    got = [m[2] for m in b.take_all()]
    assert got == [bytes(small), large]


def test_a_short_message_overtakes_a_long_one():
    a, b = Link(1), Link(2)
    a.send(2, big(400))
    rc, pkt, _ = a.next_packet(0)
    a.tx_done(OK, 0)
    b.receive(pkt.data, 0)
    a.send(2, heartbeat(9))
    rc, pkt, _ = a.next_packet(1)
    assert pkt.data[0] == lib.MSG_TYPE_HEARTBEAT  # the reply does not wait for 15 fragments


def test_the_outbox_is_bounded():
    a = Link(1)
    for i in range(lib.LINK_OUTBOX_ENTRIES):
        assert a.send(2, heartbeat(i))[0] == OK
    assert a.send(2, heartbeat(99))[0] == lib.FW_ERR_NO_MEMORY
    pump(a, [], 0)  # finished entries are reused
    assert a.send(2, heartbeat(100))[0] == OK


# ---- broadcast repair ------------------------------------------------------------------------------

def test_repeat_sends_every_fragment_in_rounds():
    a, b = Link(1, repair=lib.LINK_REPAIR_REPEAT, repeat_count=3), Link(2)
    message = big(120)
    _, mid = a.send(BROADCAST, message)
    sent = pump(a, [b], 0)
    n = len(fragments(message))
    indices = [p.data[3] for _, p in sent]
    assert indices == list(range(n)) * 3
    assert all(p.dest == BROADCAST and not p.ack and not p.data[5] & 0x80 for _, p in sent)
    assert a.state(mid) == lib.LINK_MSG_DONE
    assert [m[2] for m in b.take_all()] == [message]
    assert b.stats().frag.duplicates == 2 * n


def test_nack_repair_fills_the_gaps_of_every_receiver():
    a = Link(1)
    receivers = [Link(2 + i, seed=10 + i) for i in range(3)]
    message = big(700)
    _, mid = a.send(BROADCAST, message)
    lost = {2: {0, 5}, 3: {5, 9}, 4: {26}}  # fragment 26 is the last one
    sent = pump(a, receivers, 0, drop=lambda i, r: i in lost[r.id])
    assert all(p.data[5] & 0x80 for _, p in sent)  # FRAG_FLAG_REPAIR
    assert a.state(mid) == lib.LINK_MSG_REPAIR_WAIT
    now = 0
    nacks = []
    # each receiver NACKs nack_delay after its last fragment, in its slot of the jitter window
    delay, jitter = a.cfg.nack_delay_us, a.cfg.nack_jitter_us
    slot = jitter // lib.LINK_NACK_SLOTS
    for r in receivers:
        wake = r.poll(now)
        own = delay + (r.id % lib.LINK_NACK_SLOTS) * slot
        assert own <= wake - 0 <= own + slot + 30
        rc, pkt, _ = r.next_packet(wake)
        assert rc == OK and pkt.dest == 1 and pkt.ack
        nacks.append((wake, r, pkt))
    for wake, r, pkt in sorted(nacks, key=lambda x: x[0]):
        m = pkt.data[lib.FRAG_HEADER_BYTES:-2]
        missing = {i for i in range(m[4]) if m[5 + i // 8] >> (i % 8) & 1}
        assert missing == lost[r.id]
        assert a.receive(pkt.data, wake) == OK
        r.tx_done(OK, wake)
    assert a.stats().nacks_received == 3
    # the sender waits for the other NACKs, then repairs the union once
    first = min(w for w, _, _ in nacks)
    wake = a.poll(first)
    assert wake <= first + jitter + lib.LINK_NACK_GATHER_US
    repaired = pump(a, receivers, wake)
    assert sorted(p.data[3] for _, p in repaired) == [0, 5, 9, 26]
    for r in receivers:
        assert [m[2] for m in r.take_all()] == [message]
    wake = a.poll(wake + 10)
    done_at = wake
    a.poll(done_at)
    assert a.state(mid) == lib.LINK_MSG_DONE


def _nack(target_sender: int, mid: int, count: int, missing_set, sender: int = 9,
          message_id: int = 0) -> list[bytes]:
    missing = bytearray(lib.FRAG_MASK_BYTES)
    for i in missing_set:
        missing[i // 8] |= 1 << (i % 8)
    nack = pack(lib.MSG_TYPE_NACK, target_sender=target_sender, target_message_id=mid,
                count=count, missing=bytes(missing[:(count + 7) // 8]))
    return fragments(nack, sender=sender, message_id=message_id, type_=lib.MSG_TYPE_NACK)


@pytest.mark.parametrize("rounds_max", [0, 2, 5])
def test_nacks_while_sending_cannot_keep_a_broadcast_going(rounds_max):
    # link.h: each round sends each fragment at most once, so a message costs at most
    # (nack_rounds_max + 1) * count packets, however many NACKs come and whenever: here a
    # hostile node NACKs every fragment after every packet it hears.
    a = Link(3, nack_rounds_max=rounds_max)
    _, mid = a.send(BROADCAST, big(500))
    count = len(fragments(big(500)))
    now, sent, nack_id = 200_000, [], 0
    for _ in range(20_000):
        rc, pkt, wake = a.next_packet(now)
        if rc != OK:
            if a.state(mid) == lib.LINK_MSG_DONE:
                break
            now = max(now + 1, wake if wake != NEVER else now + 1000)
            continue
        sent.append(pkt.data[3])
        a.tx_done(OK, now)
        for f in _nack(3, mid, count, range(count), message_id=nack_id & 0xFF):
            a.receive(f, now)
        nack_id += 1
        now += 400
    assert a.state(mid) == lib.LINK_MSG_DONE
    assert len(sent) == (rounds_max + 1) * count
    # round after round, in order: never a fragment twice within one round
    assert sent == list(range(count)) * (rounds_max + 1)


def test_a_nack_that_comes_while_the_round_goes_out_is_served_in_the_next_round():
    a, b = Link(1), Link(2)
    message = big(300)
    _, mid = a.send(BROADCAST, message)
    count = len(fragments(message))
    now, sent = 0, []
    while a.state(mid) != lib.LINK_MSG_DONE:
        rc, pkt, wake = a.next_packet(now)
        if rc != OK:
            now = wake
            continue
        index = pkt.data[3]
        sent.append(index)
        if not (index == 2 and sent.count(2) == 1):  # b loses fragment 2 once
            b.receive(pkt.data, now)
        a.tx_done(OK, now)
        if len(sent) == 6:  # mid-round, b (early, as a hidden node may) NACKs fragment 2
            for f in _nack(1, mid, count, {2}, sender=2):
                a.receive(f, now)
        now += 500
    assert sent == list(range(count)) + [2]  # once in its round, once in the next
    assert [m[2] for m in b.take_all()] == [message]


def test_a_receiver_gives_up_nacking_after_nacks_max():
    a, r = Link(1), Link(2, nacks_max=3)
    message = big(200)
    a.send(BROADCAST, message)
    pump(a, [r], 0, drop=lambda i, _r: i == 1)
    now, nacks = 0, 0
    for _ in range(20):
        now = r.poll(now)
        if now == NEVER:
            break
        rc, pkt, wake = r.next_packet(now)
        if rc == OK:
            nacks += 1
            r.tx_done(OK, now)  # acked, but the sender never repairs (we drop it)
    assert nacks == 3


def test_only_one_large_broadcast_is_in_flight():
    a = Link(1)
    _, first = a.send(BROADCAST, big(300, 1))
    _, second = a.send(BROADCAST, big(300, 2))
    pump(a, [], 0)
    assert a.state(first) == lib.LINK_MSG_REPAIR_WAIT
    assert a.state(second) == lib.LINK_MSG_QUEUED
    wake = a.poll(1000)
    a.poll(wake)  # the wait ends without NACKs
    assert a.state(first) == lib.LINK_MSG_DONE
    pump(a, [], wake)
    assert a.state(second) == lib.LINK_MSG_REPAIR_WAIT


def test_a_large_message_starts_after_a_random_spread_small_ones_at_once():
    """Robots that queue their band records at the same instant must not start together."""
    starts = []
    for seed in range(8):
        a = Link(1, seed=seed, start_spread_us=100_000)
        a.send(BROADCAST, big(300))
        rc, _, wake = a.next_packet(0)
        assert rc == lib.FW_ERR_NOT_FOUND and 0 <= wake < 100_000
        assert a.next_packet(wake)[0] == OK
        starts.append(wake)
    assert len(set(starts)) == len(starts)  # each seed its own start
    b = Link(1, start_spread_us=100_000)
    b.send(2, heartbeat())
    assert b.next_packet(0)[0] == OK


# ---- listen before talk ----------------------------------------------------------------------------

def test_a_busy_channel_backs_off_a_random_growing_time():
    a = Link(1, seed=42, backoff_slot_us=100, backoff_exp_max=4)
    a.send(2, heartbeat())
    now = 1000
    waits = []
    for k in range(1, 7):
        rc, pkt, wake = a.next_packet(now, busy=True)
        assert rc == lib.FW_ERR_BUSY and pkt is None
        e = min(k, 4)
        assert now + 100 <= wake <= now + 100 * (1 << e)
        waits.append(wake - now)
        assert a.next_packet(wake - 1)[0] == lib.FW_ERR_BUSY  # still backing off
        now = wake
    assert a.stats().backoffs == 6
    rc, pkt, _ = a.next_packet(now, busy=False)
    assert rc == OK
    a.tx_done(OK, now)
    # same seed, same backoffs
    b = Link(1, seed=42, backoff_slot_us=100, backoff_exp_max=4)
    b.send(2, heartbeat())
    t = 1000
    again = []
    for _ in range(6):
        _, _, wake = b.next_packet(t, busy=True)
        again.append(wake - t)
        t = wake
    assert again == waits


def test_a_packet_sent_resets_the_backoff():
    """link.h: the exponent grows by one per busy look and is reset by a packet sent. After
    five busy looks (e = 4, up to 16 slots) and a packet out, the first busy look of the next
    message is back to e = 1: one or two slots, every time."""
    a = Link(1, seed=7, backoff_slot_us=100, backoff_exp_max=4)
    now = 1000
    for seq in range(8):
        a.send(2, heartbeat(seq + 1))
        for k in range(1, 6):
            rc, _, wake = a.next_packet(now, busy=True)
            assert rc == lib.FW_ERR_BUSY
            if k == 1:
                assert now + 100 <= wake <= now + 200, (seq, wake - now)
            now = wake
        rc, pkt, _ = a.next_packet(now, busy=False)
        assert rc == OK and pkt is not None
        a.tx_done(OK, now)
        now += 1000
    assert a.stats().backoffs == 8 * 5


def test_nothing_to_send_says_when_to_come_back():
    a = Link(1)
    assert a.next_packet(0) == (NOT_FOUND, None, NEVER)
    assert a.poll(0) == NEVER
    a.send(2, heartbeat())
    assert a.poll(5) == 5  # something to send now


# ---- receiving: foreign and malformed packets change nothing ----------------------------------------

def _state_bytes(link: Link) -> bytes:
    """The link's state without its counters."""
    raw = bytes(ffi.buffer(link.l, ffi.sizeof("struct link")))
    start = ffi.offsetof("struct link", "stats")
    end = start + ffi.sizeof("struct link_stats")
    rx_stats = ffi.offsetof("struct link", "rx") + ffi.offsetof("struct frag_reassembler", "stats")
    rx_end = rx_stats + ffi.sizeof("struct frag_stats")
    return raw[:start] + raw[end:rx_stats] + raw[rx_end:]


FOREIGN = {
    "own sender id": bytes([1, 2, 0, 0, 1, 12]) + heartbeat(),
    "type 0": bytes([0, 9, 0, 0, 1, 12]) + bytes(12),
    "type 9 (reserved)": bytes([9, 9, 0, 0, 1, 12]) + bytes(12),
    "truncated": fragments(heartbeat(), sender=9, type_=1)[0][:-1],
    "bad crc": fragments(heartbeat(), sender=9, type_=1)[0][:-1] + b"\0",
    "wrong version inside": fragments(b"\x02\x01" + bytes(8), sender=9, type_=1)[0],
    "type byte disagrees": fragments(heartbeat(), sender=9, type_=2)[0],
    "nack with bad crc": bytes([7, 9, 0, 0, 1, 7, 1, 7, 1, 0, 1, 1, 0]),
}


@pytest.mark.parametrize("packet", FOREIGN.values(), ids=FOREIGN.keys())
def test_foreign_and_malformed_packets_leave_the_state_alone(packet):
    b = Link(2)
    b.send(BROADCAST, big(200))
    before = _state_bytes(b)
    assert b.receive(packet, 10) != OK or b.take() is None
    lib.link_inbox_release(b.l)
    after = _state_bytes(b)
    if packet is FOREIGN["wrong version inside"] or packet is FOREIGN["type byte disagrees"]:
        # reassembled then refused: only the history learned the (sender, id)
        assert b.stats().messages_refused == 1
    else:
        assert after == before


def test_the_inbox_hands_out_in_order_and_take_releases_the_previous():
    a, b = Link(1), Link(2)
    for i in range(3):
        a.send(2, heartbeat(i))
    pump(a, [b], 0)
    first = b.take()
    slot = b._msg.slot
    assert first[2] == heartbeat(0)
    assert b.l.rx.slots[slot].state == lib.FRAG_SLOT_TAKEN
    assert b.take()[2] == heartbeat(1)
    assert b.l.rx.slots[slot].state == lib.FRAG_SLOT_FREE
    assert lib.link_inbox_release(b.l) == OK
    assert b.take()[2] == heartbeat(2)
    assert b.take() is None


def test_a_full_inbox_still_takes_nacks():
    a, b = Link(1), Link(2)
    for i in range(lib.FRAG_SMALL_SLOTS):
        a.send(2, heartbeat(i))
    pump(a, [b], 0)  # b's small slots are all full of unread messages
    _, mid = b.send(BROADCAST, big(300))
    pump(b, [], 10, drop=lambda i, r: True)
    nack = pack(lib.MSG_TYPE_NACK, target_sender=2, target_message_id=mid, count=12,
                missing=[0x04, 0])
    (pkt,) = fragments(nack, sender=1, message_id=77, type_=lib.MSG_TYPE_NACK)
    assert b.receive(pkt, 20) == OK and b.stats().nacks_received == 1


# ---- properties over the idealized channel -----------------------------------------------------------

MESSAGES = st.one_of(
    st.integers(0, 2**32 - 1).map(heartbeat),
    st.integers(30, 2104).map(lambda n: big(n, n)),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from([2, 3, BROADCAST]), MESSAGES), min_size=1, max_size=4),
       st.sampled_from([0.0, 0.1, 0.3]), st.integers(0, 2**16))
def test_every_message_sent_arrives_whole_and_once_with_nack_repair(sends, loss, seed):
    sim = LinkSim(loss, rng=seed)
    for node in (1, 2, 3):
        sim.add_node(node, seed=seed + node)
    mids = [sim.send(1, dest, message) for dest, message in sends]
    sim.run(30_000_000)
    for node in (2, 3):
        want = Counter(m for d, m in sends if d in (node, BROADCAST))
        got = Counter(m[2] for m in sim.nodes[node].received)
        assert got <= want  # whole and equal, never twice, never invented
        if loss == 0.0:
            assert got == want
        unicast = Counter(m for d, m in sends if d == node)
        assert unicast <= got  # acked and retried: unicast always arrives at these losses
    assert all(sim.message_state(1, mid) == lib.LINK_MSG_DONE for mid in mids)


def test_nack_repair_completes_a_band_record_at_loss_0_3_for_five_receivers():
    message = big(2001, 5)
    for seed in range(5):
        sim = LinkSim(0.3, rng=seed)
        for node in range(1, 7):
            sim.add_node(node, seed=100 * seed + node)
        sim.send(1, BROADCAST, message)
        sim.run(10_000_000)
        for node in range(2, 7):
            assert [m[2] for m in sim.nodes[node].received] == [message]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_garbage_duplicates_and_reordering_never_corrupt_what_arrives(data):
    """A receiver fed the genuine fragments of a few messages of one sender (each message's
    fragments in any order, some lost, some duplicated, late copies of earlier messages),
    mixed with bit-flipped, truncated and random packets: it delivers exactly the messages
    whose fragments all arrived, each once, byte for byte, and nothing else."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    messages = [big(int(rng.integers(30, 600)), int(rng.integers(1 << 30))) for _ in range(3)]
    messages.insert(int(rng.integers(4)), heartbeat(int(rng.integers(1 << 32))))
    stream, whole, sent = [], [], []
    for mid, message in enumerate(messages):
        frags = fragments(message, sender=5, message_id=mid + 10, type_=message[1])
        keep = [f for f in frags if rng.random() > 0.15]
        if len(keep) == len(frags):
            whole.append(message)
        chunk = keep + [f for f in keep if rng.random() < 0.3]  # duplicates
        chunk += [f for f in sent if rng.random() < 0.05]  # late copies of earlier messages
        stream += [chunk[i] for i in rng.permutation(len(chunk))]
        sent += frags
    forged = False  # a header bit flip: a valid fragment of another message id or index
    for _ in range(data.draw(st.integers(0, 40))):
        kind = rng.integers(3)
        if kind == 0:
            bad = bytearray(sent[int(rng.integers(len(sent)))])
            at = int(rng.integers(len(bad)))
            bad[at] ^= 1 << int(rng.integers(8))
            forged = forged or at < lib.FRAG_HEADER_BYTES
            junk = bytes(bad)
        elif kind == 1:
            p = sent[int(rng.integers(len(sent)))]
            junk = p[: int(rng.integers(1, len(p)))]
        else:
            junk = rng.bytes(int(rng.integers(1, 33)))
        stream.insert(int(rng.integers(len(stream) + 1)), junk)
    b = Link(2)
    got = []
    for k, packet in enumerate(stream):
        rc = b.receive(packet, 1000 + k)
        assert rc in (OK, lib.FW_ERR_INVALID_ARG, lib.FW_ERR_NO_MEMORY, lib.FW_ERR_NOT_SUPPORTED)
        got += [m[2] for m in b.take_all()]  # the robot empties its inbox as messages come
    assert len(got) == len(set(got))
    assert set(got) <= set(messages)  # nothing corrupt, nothing invented
    # A bit flip in a header can forge a fragment that disagrees with a slot, or a new
    # message id: it may cost that message, but nothing else. Without garbage, every
    # message whose fragments all arrived is delivered.
    if not forged and b.stats().frag.malformed == 0 and b.stats().packets_foreign == 0 and \
            b.stats().frag.crc_failures == 0:
        assert set(whole) <= set(got)
