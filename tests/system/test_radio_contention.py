"""The swarm's sharing end to end on the swarm medium: the goals of issue 9 on reduced setups.

- Under Bernoulli loss 0.1 and 0.3, five standing robots (one round of 15 s records: band
  records of 78 fragments) hold at least 99 % and 95 % of the swarm's records (NACK repair);
  repetition (each fragment twice) cannot carry 78 fragments: (1 - 0.1^2)^78 = 0.46 per receiver.
- Twenty robots broadcasting their records at the same instant (share slots off, no repair:
  the medium access alone) collide; listen before talk lowers the collided receptions by more
  than half (bench/bench_lbt.py measures it over more seeds and robots).
"""

from __future__ import annotations

import pytest

from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission import run_mission


def listen(robots: int, seed: int, medium: dict | None = None, **firmware) -> Config:
    """``medium``: the [radio] section (the loss model); ``firmware``: firmware sections."""
    config = Config(mission=MissionConfig(robots=robots, seed=seed, duration_s=40.0),
                    firmware=FirmwareConfig(mission="listen"))
    firmware = {**firmware, "listen": {"rounds": 1, **firmware.get("listen", {})}}
    return updated(config, radio=medium or {}, firmware=firmware)


@pytest.mark.parametrize("loss,goal", [(0.1, 0.99), (0.3, 0.95)])
def test_five_robots_hold_the_swarms_records_under_loss(loss, goal):
    result = run_mission(listen(5, 0, {"loss_model": "bernoulli", "loss_probability": loss}),
                         show_progress=False)
    assert result.completeness_min >= goal
    assert result.sync_error_us <= 100
    assert result.radio["frames_lost"] > 0  # the loss model did lose frames


def test_repetition_cannot_carry_a_band_record_at_loss_0_1():
    radio = {"loss_model": "bernoulli", "loss_probability": 0.1}
    repeat = run_mission(listen(5, 0, radio, radio={"repair": 1, "repeat_count": 2}), show_progress=False)
    # each of the 4 other robots holds a given record with probability about 0.46
    assert repeat.completeness_mean < 0.8


def _collided(lbt: int, seed: int) -> tuple[int, int]:
    result = run_mission(listen(20, seed, radio={"listen_before_talk": lbt, "repair": 0},
                                listen={"share_slot_ms": 0}), show_progress=False)
    radio = result.radio
    return radio["frames_collided"], radio["frames_delivered"] + radio["frames_collided"] + radio["frames_lost"]


def test_listen_before_talk_lowers_collisions_when_twenty_robots_broadcast_together():
    # Seed 1: of seeds 0..3 the one where listening gains least (8.8 % -> 3.3 %; seed 0 67.6 %
    # -> 1.3 %); one pair of runs keeps the test short.
    collided, receptions = _collided(0, seed=1)
    collided_lbt, receptions_lbt = _collided(1, seed=1)
    assert collided / receptions > 0.05  # collisions appear
    assert collided_lbt / receptions_lbt < 0.5 * collided / receptions


def test_a_packet_held_after_its_listen_listens_again_before_it_goes():
    """core/comms.h: before each look the radio listens a random 0..FW_LBT_LISTEN_US. Robot 0
    draws its listen for its band record; before the look, another node's band-record fragment
    arrives (replayed here) and the link's floor holds the record for 100..200 ms. When the
    record is due again, its look must follow a listen of its own, not the one drawn before
    the hold: the look's first radio access after the hold (an RPD read, or the CE toggle
    that restarts a receive period RPD must first watch) comes in a step the robot asked for
    at most FW_LBT_LISTEN_US after the step that found the record due."""
    import dataclasses

    from host.binding import lib
    from host.config import FirmwareConfig
    from host.mission.setup import build_mission

    rpd_read = 0x09  # R_REGISTER | RPD (nRF24L01+ PS §9)
    lbt_listen_us = 300  # FW_LBT_LISTEN_US (firmware/src/core/comms.h)
    config = Config(mission=MissionConfig(robots=2, seed=2, duration_s=12, clock_ppm=30.0),
                    firmware=updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 1500},
                                     listen={"rounds": 2, "period_ms": 2500, "timeout_ms": 3000}))
    setup = build_mission(config, progress=False)
    robot, chip0, chip1 = setup.robots[0], setup.devices[0].radio, setup.devices[1].radio
    heard: list = []
    transmit = setup.medium.transmit

    def tap(frame, sender, *args, **kwargs):
        if sender is chip1 and frame.payload and frame.payload[0] == lib.MSG_TYPE_BAND_RECORD:
            heard.append(frame)
        return transmit(frame, sender, *args, **kwargs)

    setup.medium.transmit = tap
    steps: list[tuple[int, int]] = []  # (step time, wake asked), robot 0's local clock
    injected: list[int] = []
    step = robot.firmware.step
    round1_slots_local = robot.clock.local_us(7_200_000)  # round 1's first slot, swarm time

    def traced(now_local: int):
        run = step(now_local)
        steps.append((now_local, run.next_wake_us))
        waiting = 0 < run.next_wake_us - now_local <= lbt_listen_us
        if not injected and now_local >= round1_slots_local and waiting and heard:
            t = setup.scheduler.now_us + 1
            frame = dataclasses.replace(heard[0], start_us=t - heard[0].duration_us)
            setup.scheduler.at(t, lambda: chip0.receive(frame, t))
            injected.append(now_local)
        return run

    robot.firmware.step = traced
    times: list[int] = []
    spi = chip0.spi_transfer

    def timed(tx: bytes, now_us: int) -> bytes:
        if tx[:1] == bytes([rpd_read]):
            times.append(robot.clock.local_us(now_us))
        return spi(tx, now_us)

    chip0.spi_transfer = timed  # the SPI bus looks the device up at each transfer
    setup.devices[0].hardware.pin_listeners[lib.HAL_PIN_RADIO_CE].append(
        lambda level, now_us: times.append(robot.clock.local_us(now_us)))
    setup.swarm.run(12_000_000)
    assert injected and times and robot.firmware.comms_report().link.floor_holds > 0
    floor_from = injected[0] + 100_000  # the floor is floor_us (100 ms) plus a random part
    look = min(t for t in times if t >= floor_from)  # the look's first access after the hold
    k = max(i for i, (t, _) in enumerate(steps) if t <= look)
    (before, asked), (at, _) = steps[k - 1], steps[k]
    assert asked == at and 0 < at - before <= lbt_listen_us, (steps[k - 3:k + 2], look)
