"""How the link keeps nodes that react to one event from transmitting together (swarmfw/link.h):
the floor's random part drawn once per floor, NACKs in slots by node id, a NACK that got no ack
tried again in its slot, a NACK held while its sender repairs for others; and the robots' radios
with auto-retransmit delays that differ by id (core/devices.c).

References: the uniform distribution the floor's jitter is drawn from (scipy's KS test), the
slot arithmetic written out from the header's contract, the nRF24L01+ SETUP_RETR field (PS+
Table 28: ARD = 250 us * (field + 1)).
"""

from __future__ import annotations

import numpy as np
from helpers.protocol import BROADCAST, OK, Link, fragments, pack
from scipy import stats

from host.binding import lib
from host.config import FirmwareConfig, updated
from host.radio import Nrf24l01
from host.radio.medium import SwarmMedium
from host.sim.hardware import RobotHardware
from host.sim.kernel import Scheduler
from host.sim.swarm import Swarm

NEVER = lib.HAL_WAKE_NEVER


def large_message(n: int = 600, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    k = n - lib.MSG_MAP_PREFIX_BYTES
    return pack(lib.MSG_TYPE_DETECTION_MAP, cells_x=8 * k, cells_y=1, first_cell=0,
                cell_count=8 * k, encoding=0, data=rng.bytes(k), data_len=k)


def another_nodes_fragments(flags: int = 0, message_id: int = 9) -> list[bytes]:
    frags = fragments(large_message(), sender=7, message_id=message_id,
                      type_=lib.MSG_TYPE_DETECTION_MAP, flags=flags)
    assert len(frags) > lib.FRAG_SMALL_FRAGMENTS_MAX
    return frags


def test_the_floor_ends_at_a_uniform_random_point_of_its_window():
    """A node holding a large message while it hears another's (23 fragments) starts it
    floor_us + U(0, floor_us) after the last one: one draw per floor. (The maximum of a draw per
    fragment, as before, would sit at the top of the window: nodes waiting together would end
    their floors together.)"""
    floor_us = 100_000
    ends = []
    for seed in range(300):
        link = Link(1, seed=seed + 1, floor_us=floor_us)
        assert link.send(BROADCAST, large_message(seed=1))[0] == OK
        t = 0
        for pkt in another_nodes_fragments():
            link.receive(pkt, t)
            t += 630
        last = t - 630
        wake = link.poll(last)
        assert wake != NEVER
        ends.append((wake - last - floor_us) / floor_us)
        rc, _, _ = link.next_packet(wake)
        assert rc == OK  # the floor is over: the message goes
    ends = np.array(ends)
    assert ends.min() >= 0 and ends.max() <= 1
    assert stats.kstest(ends, "uniform").pvalue > 0.01


def test_receivers_nack_in_their_own_slots():
    sender_frags = another_nodes_fragments(flags=lib.FRAG_FLAG_REPAIR)
    delay, jitter = None, None
    windows = []
    for node in range(lib.LINK_NACK_SLOTS):
        r = Link(node + 10, seed=3)  # ids 10..17: slots 2..7, 0, 1
        delay, jitter = r.cfg.nack_delay_us, r.cfg.nack_jitter_us
        t = 0
        for i, pkt in enumerate(sender_frags):
            if i != 3:  # every receiver misses fragment 3
                r.receive(pkt, t)
            t += 630
        last = t - 630
        at = r.poll(last)
        slot = jitter // lib.LINK_NACK_SLOTS
        k = (node + 10) % lib.LINK_NACK_SLOTS
        assert last + delay + k * slot <= at <= last + delay + (k + 1) * slot
        windows.append(k)
    assert sorted(windows) == list(range(lib.LINK_NACK_SLOTS))  # eight nodes, eight slots


def test_a_nack_that_got_no_ack_is_tried_again_in_its_slot():
    r = Link(5, seed=4)
    t = 0
    for i, pkt in enumerate(another_nodes_fragments(flags=lib.FRAG_FLAG_REPAIR)):
        if i != 2:
            r.receive(pkt, t)
        t += 630
    at = r.poll(t)
    rc, pkt, _ = r.next_packet(at)
    assert rc == OK and pkt.ack and pkt.dest == 7
    # no ack: tried again NACK_FAIL_RETRY (2 ms) plus the node's slot later, not at a fixed
    # delay that every receiver whose NACK collided would share
    r.tx_done(lib.FW_ERR_TIMEOUT, at)
    again = r.poll(at)
    slot = r.cfg.nack_jitter_us // lib.LINK_NACK_SLOTS
    k = 5 % lib.LINK_NACK_SLOTS
    assert at + 2000 + k * slot <= again <= at + 2000 + (k + 1) * slot


def test_a_nack_waits_while_its_sender_repairs_for_others():
    """Fragments it already holds (a repair round for other receivers) push the NACK back: the
    sender is transmitting and cannot hear it."""
    frags = another_nodes_fragments(flags=lib.FRAG_FLAG_REPAIR)
    r = Link(3, seed=5)
    t = 0
    for i, pkt in enumerate(frags):
        if i != 4:
            r.receive(pkt, t)
        t += 630
    first = r.poll(t)
    # the sender repairs fragments 0, 1, 2 for someone else, just before our NACK was due
    t = first - 1000
    for pkt in frags[:3]:
        assert r.receive(pkt, t) == OK  # duplicates
        t += 630
    later = r.poll(t)
    assert later >= t - 630 + r.cfg.nack_delay_us
    assert r.stats().frag.duplicates == 3


def test_robots_auto_retransmit_delays_differ_by_id():
    scheduler = Scheduler()
    medium = SwarmMedium(scheduler)
    swarm = Swarm(scheduler)
    radios = []
    for i in range(5):
        hardware = RobotHardware(clock=lambda: scheduler.now_us, seed=i)
        radio = Nrf24l01(scheduler, medium, name=f"robot{i}")
        radio.attach(hardware)
        radios.append(radio)
        swarm.add(hardware, updated(FirmwareConfig(), mission="heartbeat", robot_id=i, swarm_size=5))
    swarm.run(500_000)  # the radios are configured
    base = FirmwareConfig().radio.retry_delay_us
    assert [r.registers.retransmit_delay_us for r in radios] == [base + 250 * (i % 4) for i in range(5)]
    assert all(r.registers.retransmit_count == FirmwareConfig().radio.retries for r in radios)
