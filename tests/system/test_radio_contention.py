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
