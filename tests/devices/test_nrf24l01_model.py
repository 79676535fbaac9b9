"""nRF24L01(+) model alone: register semantics, FIFOs, timing and the air interface.

Expected values come from the nRF24L01+ Product Specification v1.0 ("PS+") and the
nRF24L01 Product Specification v2.0 ("PS"), not from the model.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.radio import ModelRig, ScriptedMedium

from host.radio import (
    RATE_1MBPS,
    RATE_2MBPS,
    RATE_250KBPS,
    AirFrame,
    Mode,
    Nrf24Config,
    Nrf24Faults,
    PointToPointMedium,
    air_time_us,
)
from host.radio import nrf24l01 as chip
from host.sim.kernel import Scheduler

# PS+ Table 28 reset values (one-byte registers).
PS_RESET = {
    0x00: 0x08, 0x01: 0x3F, 0x02: 0x03, 0x03: 0x03, 0x04: 0x03, 0x05: 0x02, 0x06: 0x0E,
    0x07: 0x0E, 0x08: 0x00, 0x09: 0x00, 0x0C: 0xC3, 0x0D: 0xC4, 0x0E: 0xC5, 0x0F: 0xC6,
    0x11: 0, 0x12: 0, 0x13: 0, 0x14: 0, 0x15: 0, 0x16: 0, 0x17: 0x11, 0x1C: 0, 0x1D: 0,
}


def rig(medium=None, **kw) -> ModelRig:
    return ModelRig(Scheduler() if medium is None else medium._scheduler, medium, **kw)


def pair(loss: float = 0.0, seed: int = 0, medium_cls=None, **medium_kw):
    s = Scheduler()
    medium = (PointToPointMedium(s, loss_probability=loss, rng=seed) if medium_cls is None
              else medium_cls(s, **medium_kw))
    tx = ModelRig(s, medium, name="ptx")
    rx = ModelRig(s, medium, name="prx")
    return s, medium, tx, rx


def frames_of(medium, sender: int, ack: bool | None = None) -> list[AirFrame]:
    out = []
    for entry in medium.frames:
        index, frame = (entry.sender, entry.frame) if hasattr(entry, "frame") else entry
        if index == sender and (ack is None or frame.is_ack == ack):
            out.append(frame)
    return out


def setup_link(tx: ModelRig, rx: ModelRig, width: int = 4, retr: int = 0x13) -> None:
    """Both on the reset addresses (P0 E7E7E7E7E7 = TX_ADDR), static width on pipe 0."""
    for r in (tx, rx):
        r.w(chip.RX_PW_P0, width)
        r.w(chip.SETUP_RETR, retr)
    rx.power_up(prim_rx=True)
    tx.power_up(prim_rx=False)
    rx.ce(True)
    rx.run_for(200)


# ---- register map -----------------------------------------------------------------------------

def test_reset_values_match_the_register_table():
    r = rig()
    for reg, value in PS_RESET.items():
        assert r.r1(reg) == value, f"register 0x{reg:02x}"
    assert r.r(chip.RX_ADDR_P0, 5) == b"\xe7" * 5
    assert r.r(chip.RX_ADDR_P1, 5) == b"\xc2" * 5
    assert r.r(chip.TX_ADDR, 5) == b"\xe7" * 5
    assert r.chip.mode == Mode.POWER_DOWN


def test_nrf24l01_variant_resets_rf_setup_to_0x0f_and_has_no_250kbps():
    r = rig(config=Nrf24Config(plus=False))
    assert r.r1(chip.RF_SETUP) == 0x0F  # PS Table 27
    r.w(chip.RF_SETUP, 0x26)  # RF_DR_LOW is not a bit of the nRF24L01
    assert r.r1(chip.RF_SETUP) == 0x06


def test_status_is_shifted_out_first_on_every_command():
    s, medium, tx, rx = pair()
    setup_link(tx, rx)
    tx.load(b"abcd")
    tx.pulse()
    tx.run_for(1000)
    expected = rx.chip.status_register()
    assert expected == 0x40  # RX_DR, payload from pipe 0 at the head
    commands = [
        (chip.CMD_R_REGISTER | chip.RF_CH, 0), (chip.CMD_W_REGISTER | chip.RF_CH, 5),
        (chip.CMD_R_RX_PL_WID, 0), (chip.CMD_REUSE_TX_PL,), (chip.CMD_FLUSH_TX,),
        (chip.CMD_W_TX_PAYLOAD, 1, 2), (chip.CMD_W_ACK_PAYLOAD, 1), (chip.CMD_ACTIVATE, 0x73),
        (0x18,), (chip.CMD_NOP,),
    ]
    for cmd in commands:
        out = rx.xfer(*cmd)
        assert out[0] == rx.chip.status_register() or out[0] == expected, hex(cmd[0])
        assert out[0] & 0x70 == 0x40 and (out[0] >> 1) & 7 == 0
    # R_RX_PAYLOAD: the STATUS shifted out is the one before the payload left the FIFO.
    out = rx.xfer(chip.CMD_R_RX_PAYLOAD, 0, 0, 0, 0)
    assert out[0] == 0x40 and out[1:] == b"abcd"
    assert (rx.status() >> 1) & 7 == 7  # RX FIFO empty now


def test_read_only_and_reserved_bits():
    r = rig()
    r.w(chip.CONFIG, 0xF8)
    assert r.r1(chip.CONFIG) == 0x78  # bit 7 reserved, reads 0
    r.w(chip.OBSERVE_TX, 0xFF)
    r.w(chip.FIFO_STATUS, 0x00)
    r.w(chip.RPD, 0xFF)
    assert (r.r1(chip.OBSERVE_TX), r.r1(chip.FIFO_STATUS), r.r1(chip.RPD)) == (0, 0x11, 0)
    r.w(chip.STATUS, 0x0F)  # RX_P_NO and TX_FULL are read-only
    assert r.status() == 0x0E
    r.w(chip.EN_AA, 0xFF)
    r.w(chip.RF_CH, 0xFF)
    r.w(chip.RX_PW_P0 + 3, 0xFF)
    assert (r.r1(chip.EN_AA), r.r1(chip.RF_CH), r.r1(chip.RX_PW_P0 + 3)) == (0x3F, 0x7F, 0x3F)


def test_multibyte_addresses_are_lsbyte_first_and_partial_writes_change_only_given_bytes():
    r = rig()
    r.w(chip.TX_ADDR, 1, 2, 3, 4, 5)
    assert r.r(chip.TX_ADDR, 5) == bytes([1, 2, 3, 4, 5])
    r.w(chip.TX_ADDR, 9)
    assert r.r(chip.TX_ADDR, 5) == bytes([9, 2, 3, 4, 5])
    r.w(chip.RX_ADDR_P2 + 1, 0x77, 0x88)  # one-byte register: the second byte is ignored
    assert r.r(chip.RX_ADDR_P2 + 1, 2) == bytes([0x77, 0])


def test_irq_flags_are_write_one_to_clear_and_drive_the_active_low_pin():
    s, medium, tx, rx = pair()
    setup_link(tx, rx, retr=0x00)
    for r in (tx, rx):
        r.w(chip.EN_AA, 0x00)  # no ack (ShockBurst on both): TX_DS at the end of the packet
    tx.load(b"wxyz")
    tx.pulse()
    tx.run_for(1000)
    assert tx.status() & 0x70 == chip.TX_DS
    assert tx.irq_levels[-1][1] is False  # asserted = low
    tx.w(chip.STATUS, 0x00)  # writing 0 clears nothing
    assert tx.status() & chip.TX_DS
    tx.w(chip.STATUS, chip.RX_DR | chip.MAX_RT)  # other bits: TX_DS stays
    assert tx.status() & chip.TX_DS
    tx.w(chip.STATUS, chip.TX_DS)
    assert tx.status() & 0x70 == 0
    assert tx.irq_levels[-1][1] is True
    # RX side: RX_DR drives the pin unless MASK_RX_DR is set.
    assert rx.chip.irq_asserted
    rx.w(chip.CONFIG, rx.r1(chip.CONFIG) | chip.MASK_RX_DR)
    assert not rx.chip.irq_asserted and rx.status() & chip.RX_DR  # flag stays, pin released
    rx.w(chip.CONFIG, rx.r1(chip.CONFIG) & ~chip.MASK_RX_DR)
    assert rx.chip.irq_asserted


def test_crc_length_and_en_crc_forced_by_en_aa():
    r = rig()
    r.w(chip.CONFIG, 0x00)  # EN_CRC = 0, but EN_AA = 0x3F forces it: 1 byte
    assert r.chip.crc_bytes == 1
    r.w(chip.CONFIG, chip.CRCO)
    assert r.chip.crc_bytes == 2
    r.w(chip.EN_AA, 0x00)
    assert r.chip.crc_bytes == 0  # neither EN_CRC nor auto-ack: no CRC
    r.w(chip.CONFIG, chip.EN_CRC)
    assert r.chip.crc_bytes == 1


# ---- FIFOs ----------------------------------------------------------------------------------------

def test_tx_fifo_holds_three_payloads_and_reports_full():
    r = rig()
    for i in range(3):
        r.load(bytes([i]))
    assert r.status() & chip.TX_FULL
    assert r.r1(chip.FIFO_STATUS) == chip.FIFO_TX_FULL | chip.FIFO_RX_EMPTY
    r.load(b"\x09")
    assert r.chip.stats.tx_fifo_overflows == 1 and len(r.chip.tx_fifo) == 3
    r.xfer(chip.CMD_FLUSH_TX)
    assert r.r1(chip.FIFO_STATUS) == 0x11 and not r.status() & chip.TX_FULL


def test_a_33_byte_payload_write_sends_only_32_bytes():
    s, medium, tx, rx = pair()
    setup_link(tx, rx, width=32)
    payload = bytes(range(33))
    tx.load(payload)
    tx.pulse()
    tx.run_for(2000)
    sent = frames_of(medium, 0, ack=False)
    assert [len(f.payload) for f in sent] == [32]
    assert sent[0].payload == payload[:32]
    assert tx.chip.stats.tx_payload_truncated == 1
    assert rx.read_payload(32) == payload[:32]


def test_rx_fifo_full_discards_and_does_not_ack_the_fourth_packet():
    s, medium, tx, rx = pair()
    setup_link(tx, rx, retr=0x12)  # ARD 500 us, ARC 2
    for i in range(4):
        tx.load(bytes([i, i, i, i]))
        tx.pulse()
        tx.run_for(3000)
        if i < 3:
            assert tx.status() & 0x70 == chip.TX_DS, i
            tx.w(chip.STATUS, chip.TX_DS)
    assert rx.r1(chip.FIFO_STATUS) & chip.FIFO_RX_FULL
    assert tx.status() & chip.MAX_RT  # the 4th got no ACK: 1 + ARC attempts
    assert rx.chip.stats.rx_fifo_overflows == 3
    assert [rx.read_payload(4)[0] for _ in range(3)] == [0, 1, 2]
    assert rx.r1(chip.FIFO_STATUS) & chip.FIFO_RX_EMPTY


def test_dynamic_payload_width_and_static_width_mismatch():
    s, medium, tx, rx = pair()
    for r in (tx, rx):
        r.w(chip.FEATURE, chip.EN_DPL)
        r.w(chip.DYNPD, 0x01)
    setup_link(tx, rx, width=0)  # RX_PW ignored with DPL
    tx.load(b"hello")
    tx.pulse()
    tx.run_for(1000)
    assert rx.xfer(chip.CMD_R_RX_PL_WID, 0)[1] == 5
    assert rx.read_payload(5) == b"hello"
    # Static on the receiver, 4 bytes expected, 5 sent: the CRC cannot match, nothing stored.
    rx.w(chip.DYNPD, 0x00)
    rx.w(chip.RX_PW_P0, 4)
    for r in (tx, rx):
        r.w(chip.STATUS, 0x70)
    tx.load(b"world")
    tx.pulse()
    tx.run_for(3000)
    assert rx.chip.stats.width_mismatch >= 1 and rx.status() & chip.RX_DR == 0
    assert tx.status() & chip.MAX_RT


def test_pipes_2_to_5_share_the_upper_bytes_of_pipe_1():
    s, medium, tx, rx = pair()
    rx.w(chip.RX_ADDR_P1, 0x10, 0x20, 0x30, 0x40, 0x50)
    rx.w(chip.RX_ADDR_P2 + 1, 0x13)  # pipe 3
    rx.w(chip.EN_RXADDR, 0x0B)  # pipes 0, 1, 3
    rx.w(chip.RX_PW_P0 + 3, 2)
    rx.w(chip.EN_AA, 0x00)
    tx.w(chip.EN_AA, 0x00)
    for r in (tx, rx):
        r.w(chip.SETUP_RETR, 0x00)
    rx.power_up(prim_rx=True)
    tx.power_up(prim_rx=False)
    rx.ce(True)
    rx.run_for(200)
    for address, expect_pipe in (((0x13, 0x20, 0x30, 0x40, 0x50), 3),
                                 ((0x13, 0x21, 0x30, 0x40, 0x50), None),  # upper bytes differ
                                 ((0x14, 0x20, 0x30, 0x40, 0x50), None)):  # pipe 4: disabled
        tx.w(chip.TX_ADDR, *address)
        tx.load(b"ok")
        tx.pulse()
        tx.run_for(1000)
        if expect_pipe is None:
            assert (rx.status() >> 1) & 7 == 7
        else:
            assert (rx.status() >> 1) & 7 == expect_pipe
            assert rx.read_payload(2) == b"ok"


# ---- power, CE and timing -------------------------------------------------------------------------

def test_power_up_takes_tpd2stby_and_tx_starts_130us_after_ce():
    s, medium, tx, rx = pair()
    for r in (tx, rx):
        r.w(chip.RX_PW_P0, 1)
    rx.power_up(prim_rx=True)
    rx.ce(True)
    tx.load(b"x")
    tx.w(chip.CONFIG, chip.EN_CRC | chip.PWR_UP)
    tx.ce(True)  # CE already high during the oscillator start-up
    tx.run_for(1499)
    assert tx.chip.mode == Mode.START_UP and not medium.frames
    tx.run_for(1)
    assert tx.chip.mode == Mode.TX_SETTLING
    tx.run_for(200)
    first = frames_of(medium, 0, ack=False)[0]
    assert first.start_us == 1500 + 1500 + 130  # rx power-up, tx power-up, Tstby2a


def test_ce_pulse_shorter_than_10us_sends_nothing_and_one_pulse_sends_one_packet():
    s, medium, tx, rx = pair()
    setup_link(tx, rx, width=1, retr=0x00)
    for r in (tx, rx):
        r.w(chip.EN_AA, 0x00)
    for i in range(3):
        tx.load(bytes([i]))
    tx.pulse(width_us=9)
    tx.run_for(1000)
    assert not frames_of(medium, 0)
    tx.pulse(width_us=10)
    tx.run_for(1000)
    assert len(frames_of(medium, 0)) == 1 and len(tx.chip.tx_fifo) == 2
    # CE held high: the rest goes out back to back, then standby-II.
    t0 = s.now_us
    tx.ce(True)
    tx.run_for(2000)
    sent = frames_of(medium, 0)
    assert [f.payload for f in sent] == [b"\x00", b"\x01", b"\x02"]
    assert sent[1].start_us == t0 + 130
    assert sent[2].start_us == sent[1].end_us + 130
    assert tx.chip.mode == Mode.STANDBY_II
    tx.load(b"\x03")  # standby-II: new data leaves at once (after settling)
    tx.run_for(500)
    assert frames_of(medium, 0)[-1].payload == b"\x03"


def test_receiver_hears_only_after_rx_settling():
    s, medium, tx, rx = pair()
    for r in (tx, rx):
        r.w(chip.RX_PW_P0, 1)
        r.w(chip.EN_AA, 0)
        r.w(chip.SETUP_RETR, 0)
    rx.power_up(prim_rx=True)
    tx.power_up(prim_rx=False)
    tx.load(b"a")
    tx.ce(True)
    rx.run_for(60)
    rx.ce(True)  # the packet starts 70 us later, before the receiver has settled (130 us)
    s.run(s.now_us + 1000)
    assert rx.chip.stats.frames_not_heard == 1 and rx.status() & chip.RX_DR == 0
    tx.load(b"b")
    s.run(s.now_us + 1000)
    assert rx.read_payload(1) == b"b"


# ---- Enhanced ShockBurst ------------------------------------------------------------------------

@pytest.mark.parametrize("arc", [0, 3, 15])
def test_max_rt_after_one_plus_arc_attempts_counted_in_observe_tx(arc):
    s = Scheduler()
    medium = PointToPointMedium(s)
    tx = ModelRig(s, medium)  # nobody listens
    tx.w(chip.SETUP_RETR, 0x10 | arc)  # ARD 500 us
    tx.power_up(prim_rx=False)
    tx.load(b"ping")
    tx.pulse()
    s.run(s.now_us + 20000)
    sent = frames_of(medium, 0)
    assert len(sent) == 1 + arc
    for a, b in zip(sent, sent[1:]):
        assert b.start_us - a.end_us == 500  # ARD: end of packet to start of retransmit
    assert tx.status() & 0x70 == chip.MAX_RT
    assert tx.r1(chip.OBSERVE_TX) == 0x10 | arc  # PLOS_CNT 1, ARC_CNT = ARC
    assert not tx.r1(chip.FIFO_STATUS) & chip.FIFO_TX_EMPTY  # payload NOT removed
    # MAX_RT blocks further transmission until cleared.
    tx.pulse()
    s.run(s.now_us + 20000)
    assert len(frames_of(medium, 0)) == 1 + arc
    tx.w(chip.STATUS, chip.MAX_RT)
    tx.pulse()
    s.run(s.now_us + 20000)
    resent = frames_of(medium, 0)[1 + arc:]
    assert len(resent) == 1 + arc and resent[0].pid == sent[0].pid  # same packet, same PID
    assert tx.r1(chip.OBSERVE_TX) >> 4 == 2
    tx.w(chip.RF_CH, 10)  # writing RF_CH resets PLOS_CNT
    assert tx.r1(chip.OBSERVE_TX) >> 4 == 0


def test_plos_cnt_counts_lost_packets_and_saturates_at_15():
    # PS+ Table 28, OBSERVE_TX.PLOS_CNT (bits 7:4): "Count lost packets. The counter is overflow
    # protected to 15, and discontinues at max until reset. The counter is reset by writing to
    # RF_CH." A packet is lost when MAX_RT ends its transaction.
    s = Scheduler()
    medium = PointToPointMedium(s)
    tx = ModelRig(s, medium)  # nobody listens: every packet is lost
    tx.w(chip.SETUP_RETR, 0x00)  # ARD 250 us, ARC 0: one attempt per packet
    tx.power_up(prim_rx=False)
    tx.load(b"lost")
    seen = []
    for _ in range(18):
        tx.pulse()
        s.run(s.now_us + 1000)
        assert tx.status() & chip.MAX_RT
        seen.append(tx.r1(chip.OBSERVE_TX))
        tx.w(chip.STATUS, chip.MAX_RT)
    assert seen == [min(k, 15) << 4 for k in range(1, 19)]  # ARC_CNT stays 0
    assert len(frames_of(medium, 0)) == 18  # saturation does not stop the chip from sending
    tx.w(chip.RF_CH, 2)
    assert tx.r1(chip.OBSERVE_TX) == 0x00


def test_acked_packet_sets_tx_ds_when_the_ack_arrives():
    s, medium, tx, rx = pair()
    setup_link(tx, rx)
    tx.load(b"data")
    tx.pulse()
    s.run(s.now_us + 1000)
    data = frames_of(medium, 0)
    acks = frames_of(medium, 1, ack=True)
    assert len(data) == 1 and len(acks) == 1
    assert acks[0].start_us == data[0].end_us + 130 and acks[0].payload == b""
    assert acks[0].pid == data[0].pid and acks[0].address == data[0].address
    assert tx.status() & 0x70 == chip.TX_DS and tx.r1(chip.OBSERVE_TX) == 0
    assert rx.read_payload(4) == b"data"


@pytest.mark.parametrize("ard_code,acked", [(0, False), (1, True)])
def test_250kbps_needs_ard_of_500us(ard_code, acked):
    # PS+ §7.4.2: the ACK (130 us turnaround + 292 us on air at 250 kbps) must fit in ARD.
    s, medium, tx, rx = pair()
    for r in (tx, rx):
        r.w(chip.RF_SETUP, 0x26)
    setup_link(tx, rx, retr=(ard_code << 4) | 2)
    tx.load(b"slow")
    tx.pulse()
    s.run(s.now_us + 10000)
    assert bool(tx.status() & chip.TX_DS) is acked
    assert bool(tx.status() & chip.MAX_RT) is not acked


def test_lost_ack_gives_a_retransmission_that_the_receiver_discards_as_a_copy():
    lost = []

    def drop_first_ack(frame, receiver):
        if frame.is_ack and not lost:
            lost.append(frame)
            return True
        return False

    s, medium, tx, rx = pair(medium_cls=ScriptedMedium, drop=drop_first_ack)
    setup_link(tx, rx)
    tx.load(b"once")
    tx.pulse()
    s.run(s.now_us + 5000)
    assert tx.status() & chip.TX_DS and tx.r1(chip.OBSERVE_TX) & 0x0F == 1
    assert rx.chip.stats.duplicates_discarded == 1
    assert len(rx.chip.rx_fifo) == 1


def test_noack_needs_en_dyn_ack_and_gets_no_ack():
    s, medium, tx, rx = pair()
    setup_link(tx, rx)
    tx.load(b"cast", no_ack=True)
    assert not tx.chip.tx_fifo and tx.chip.stats.commands_ignored == 1
    tx.w(chip.FEATURE, chip.EN_DYN_ACK)
    tx.load(b"cast", no_ack=True)
    tx.pulse()
    s.run(s.now_us + 1000)
    data = frames_of(medium, 0)
    assert len(data) == 1 and data[0].no_ack
    assert not frames_of(medium, 1, ack=True)
    assert tx.status() & chip.TX_DS  # at the end of the packet, no ACK wait
    assert rx.read_payload(4) == b"cast"


def test_ack_is_missed_when_rx_addr_p0_differs_from_tx_addr():
    s, medium, tx, rx = pair()
    tx.w(chip.RX_ADDR_P0, 1, 2, 3, 4, 5)
    rx.w(chip.RX_ADDR_P0, 0xE7, 0xE7, 0xE7, 0xE7, 0xE7)
    setup_link(tx, rx, retr=0x11)
    tx.load(b"lost")
    tx.pulse()
    s.run(s.now_us + 5000)
    assert tx.status() & chip.MAX_RT and rx.chip.stats.acks_sent == 2


def test_reuse_tx_pl_resends_the_last_payload():
    s, medium, tx, rx = pair()
    setup_link(tx, rx, retr=0)
    for r in (tx, rx):
        r.w(chip.EN_AA, 0)
    tx.load(b"beac")
    tx.pulse()
    s.run(s.now_us + 1000)
    tx.xfer(chip.CMD_REUSE_TX_PL)
    assert tx.r1(chip.FIFO_STATUS) & chip.FIFO_TX_REUSE
    tx.pulse()
    s.run(s.now_us + 1000)
    sent = frames_of(medium, 0)
    assert [f.payload for f in sent] == [b"beac", b"beac"] and sent[0].pid == sent[1].pid
    tx.load(b"next")  # a new payload ends the reuse
    assert not tx.r1(chip.FIFO_STATUS) & chip.FIFO_TX_REUSE


def test_nrf24l01_features_need_activate():
    r = rig(config=Nrf24Config(plus=False))
    r.w(chip.FEATURE, chip.EN_DYN_ACK)
    assert r.r1(chip.FEATURE) == 0
    r.xfer(chip.CMD_ACTIVATE, 0x73)
    r.w(chip.FEATURE, chip.EN_DYN_ACK)
    assert r.r1(chip.FEATURE) == chip.EN_DYN_ACK
    r.xfer(chip.CMD_ACTIVATE, 0x73)  # toggles off again
    assert r.r1(chip.FEATURE) == 0
    plus = rig()
    plus.xfer(chip.CMD_ACTIVATE, 0x73)  # the nRF24L01+ ignores it, features always on
    plus.w(chip.FEATURE, chip.EN_DYN_ACK)
    assert plus.r1(chip.FEATURE) == chip.EN_DYN_ACK


# ---- faults ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("stuck", [0xFF, 0x00])
def test_a_chip_that_does_not_answer(stuck):
    r = rig(faults=Nrf24Faults(miso_stuck=stuck))
    assert r.xfer(chip.CMD_R_REGISTER | chip.SETUP_AW, 0) == bytes([stuck, stuck])
    r.w(chip.RF_CH, 9)
    r.chip.faults.miso_stuck = None
    assert r.r1(chip.RF_CH) == 0x02  # the write was not taken either


def test_read_only_registers_fault_and_brown_out():
    r = rig(faults=Nrf24Faults(registers_read_only=True))
    r.w(chip.RF_CH, 9)
    assert r.r1(chip.RF_CH) == 0x02
    r.chip.faults.registers_read_only = False
    r.w(chip.RF_CH, 9)
    r.power_up(prim_rx=True)
    r.load(b"x")
    r.chip.brown_out(r.s.now_us)
    assert r.r1(chip.RF_CH) == 0x02 and r.r1(chip.CONFIG) == 0x08
    assert r.r1(chip.FIFO_STATUS) == 0x11 and r.chip.mode == Mode.POWER_DOWN


# ---- air frames and medium --------------------------------------------------------------------------

def test_air_time_follows_the_packet_format():
    # PS+ §7.3: 8 * (1 + 5 + 32 + 2) + 9 = 329 bits.
    assert air_time_us(5, 32, 2, RATE_1MBPS) == 329
    assert air_time_us(5, 32, 2, RATE_2MBPS) == 165  # 164.5 rounded up
    assert air_time_us(5, 32, 2, RATE_250KBPS) == 1316
    assert air_time_us(5, 0, 2, RATE_1MBPS) == 73  # an ACK
    assert air_time_us(3, 1, 1, RATE_1MBPS, enhanced=False) == 48
    with pytest.raises(ValueError):
        air_time_us(5, 33, 2, RATE_1MBPS)
    with pytest.raises(ValueError):
        AirFrame(channel=1, data_rate_bps=RATE_1MBPS, address=b"12345", payload=b"x", pid=0,
                 no_ack=False, crc_bytes=2, start_us=0, duration_us=1)


def test_frames_carry_the_chip_settings():
    s, medium, tx, rx = pair()
    tx.w(chip.RF_CH, 40)
    tx.w(chip.SETUP_AW, 0x01)
    tx.w(chip.RF_SETUP, 0x0E)
    tx.w(chip.CONFIG, chip.EN_CRC | chip.CRCO)
    tx.power_up(prim_rx=False, extra=chip.CRCO)
    tx.load(b"\x01\x02")
    tx.pulse()
    s.run(s.now_us + 3000)
    f = frames_of(medium, 0)[0]
    assert (f.channel, f.data_rate_bps, f.address, f.crc_bytes, f.enhanced) == (
        40, RATE_2MBPS, b"\xe7\xe7\xe7", 2, True)
    assert f.duration_us == air_time_us(3, 2, 2, RATE_2MBPS)


def test_point_to_point_loss_is_seeded_and_near_its_probability():
    def run(seed):
        s = Scheduler()
        medium = PointToPointMedium(s, loss_probability=0.3, rng=np.random.default_rng(seed))
        a, b = ModelRig(s, medium), ModelRig(s, medium)
        for i in range(2000):
            medium.transmit(AirFrame.build(channel=2, data_rate_bps=RATE_2MBPS, address=b"\xe7" * 5,
                                           payload=b"x", pid=i & 3, no_ack=True, crc_bytes=1,
                                           start_us=s.now_us), a.chip)
        # Only b (attach index 1) can lose a frame: the sender never hears its own.
        assert all(t.lost_to in ([], [medium._index(b.chip)]) for t in medium.frames)
        return [t.lost_to for t in medium.frames], medium.stats

    lost1, stats = run(7)
    lost2, _ = run(7)
    assert lost1 == lost2
    assert 0.26 < stats.deliveries_lost / stats.deliveries < 0.34
    with pytest.raises(ValueError):
        PointToPointMedium(Scheduler(), loss_probability=1.5)
