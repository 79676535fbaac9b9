"""The listen mission's sharing metrics: records held, completeness, the records' time stamps.

References: completeness is counted again from the firmware's own report; the true time of a
record's sample 0 comes from the MPU6050 model's sample clock ([RM 4.2]: samples every
(1 + SMPLRT_DIV) ms from wake-up, the first FIFO sample the first one after the FIFO start),
not from its FIFO log that the runner reads.
"""

from __future__ import annotations

import json

import pytest

from host.cli import main
from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission import run_mission
from host.mission.references import record_groups
from host.mission.setup import build_mission

from helpers.radio import impostor_station, position_reply

ROUNDS = 2


def small(seed: int = 2, robots: int = 3, ppm: float = 30.0, **mission) -> Config:
    """Short records, two rounds: the sharing in a few hundred ms of wall time."""
    return Config(mission=MissionConfig(robots=robots, seed=seed, duration_s=20, clock_ppm=ppm,
                                        **mission),
                  firmware=updated(FirmwareConfig(mission="listen"), imu={"record_duration_ms": 1500},
                                   listen={"rounds": ROUNDS, "period_ms": 2500, "timeout_ms": 3000}))


@pytest.fixture(scope="module")
def run():
    return run_mission(small(), show_progress=False)


def test_each_robot_reports_the_records_it_holds(run):
    for result, report in zip(run.robot_results, run.robot_reports):
        assert report["state"] == "done"
        assert result["records_held"] == ROUNDS * run.robots  # no loss: everyone's
        assert result["completeness"] == 1.0
    assert run.completeness_min == run.completeness_mean == 1.0


@pytest.mark.parametrize("seed", [2, 7])
@pytest.mark.parametrize("ppm", [0.0, 30.0, 100.0])
def test_every_record_is_stamped_with_its_first_sample_within_100_us(seed, ppm):
    config = small(seed=seed, ppm=ppm)
    setup = build_mission(config, progress=False)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    listen = config.firmware.listen
    late_starts = []
    for index, robot in enumerate(setup.robots):
        report, _ = robot.firmware.listen_result()
        imu = setup.devices[index].imu
        assert report.rounds_recorded == ROUNDS and report.stamps_exact == (1 << ROUNDS) - 1
        starts = record_groups(setup.record_starts_us[index], report.samples * imu.sample_period_us)
        for r, fifo_start in enumerate(starts):
            sample0 = imu.next_sample_us(fifo_start)  # the chip's sample clock
            stamp = int(report.first_sample_swarm_us[r])
            assert abs(stamp - sample0) <= 100, (index, r, stamp, sample0)
            late_starts.append(sample0 - (listen.first_record_ms + r * listen.period_ms) * 1000)
    # The stamp is not the round's nominal instant: sample 0 comes up to a period after it.
    assert max(late_starts) > 100


def test_the_run_reports_the_worst_stamp_error(run):
    errors = [abs(e) for r in run.robot_results for e in r["sync_errors_us"]]
    assert len(errors) == ROUNDS * run.robots
    assert run.sync_error_us == max(errors) <= 100
    assert all(all(r["stamps_exact"]) for r in run.robot_results)


def test_completeness_counts_what_each_robot_holds_of_the_swarm():
    # Without repair, under heavy loss, robots miss records: completeness is held / (rounds x
    # robots), own records included, least and mean over the robots.
    config = small(seed=4)
    config = updated(config, radio={"loss_model": "bernoulli", "loss_probability": 0.5},
                     firmware={"listen": {"timeout_ms": 500}, "radio": {"repair": 0}})
    result = run_mission(config, show_progress=False)
    held = [r["records_held"] for r in result.robot_results]
    assert all(ROUNDS <= h <= ROUNDS * result.robots for h in held)
    shares = [h / (ROUNDS * result.robots) for h in held]
    assert result.completeness_min == min(shares) < 1.0
    assert result.completeness_mean == pytest.approx(sum(shares) / len(shares))


def test_metrics_and_summary_carry_the_sharing(tmp_path, capsys):
    path = tmp_path / "m.toml"
    path.write_text("[mission]\nrobots = 2\nduration_s = 20\n[firmware]\nmission = \"listen\"\n[firmware.imu]\nrecord_duration_ms = 1500\n"
                    "[firmware.listen]\nrounds = 2\nperiod_ms = 2500\ntimeout_ms = 3000\n")
    assert main(["run", "--config", str(path), "--quiet", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["completeness_min"] == metrics["completeness_mean"] == 1.0
    assert 0 <= metrics["sync_error_us"] <= 100
    assert [r["records_held"] for r in metrics["robot_results"]] == [4, 4]
    assert "completeness    min 1.000, mean 1.000" in out
    assert f"sync error      {metrics['sync_error_us']} µs at most" in out
    assert "held  sync (µs)" in out


def test_other_missions_have_no_sharing_metrics(tmp_path):
    assert main(["run", "--mission", "heartbeat", "--robots", "2", "--duration", "1.5", "--quiet",
                 "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert not {"completeness_min", "completeness_mean", "sync_error_us"} & set(metrics)


def test_record_groups_keep_the_last_restart_of_each_record():
    assert record_groups([100, 900, 5000, 5100, 5300, 20000], 1000) == [900, 5300, 20000]
    assert record_groups([], 1000) == []
    with pytest.raises(ValueError, match="record_us"):
        record_groups([1], 0)


def _first_band_fragment_us(setup) -> dict[tuple[int, int], int]:
    """(robot, round) -> start of the first fragment of its band record on the air."""
    from host.binding import lib

    first: dict[tuple[int, int], int] = {}
    message_round: dict[tuple[int, int], int] = {}
    for f in setup.medium.frames:
        p = f.frame.payload
        if f.frame.is_ack or p[0] != lib.MSG_TYPE_BAND_RECORD:
            continue
        key = (p[1], p[2])  # sender node, message id: the rounds in order of their ids
        message_round.setdefault(key, len([k for k in message_round if k[0] == p[1]]))
        first.setdefault((p[1], message_round[key]), f.start_us)
    return first


def test_robots_share_in_turn_by_id():
    config = updated(small(robots=4), firmware={"listen": {"share_slot_ms": 300}})
    setup = build_mission(config, progress=False, frame_trace=100_000)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    first = _first_band_fragment_us(setup)
    listen, imu = config.firmware.listen, config.firmware.imu
    for r in range(ROUNDS):
        record_end_us = (listen.first_record_ms + r * listen.period_ms + imu.record_duration_ms) * 1000
        for robot in range(4):
            slot_us = record_end_us + 200_000 + robot * 300_000  # the share margin, then the slots
            # the link spreads a large message's start over its start_spread_us (100 ms)
            assert slot_us <= first[(robot, r)] <= slot_us + 100_000 + 5_000, (robot, r)


def test_a_slot_never_exceeds_the_period_shared_by_the_swarm():
    # 4 robots x 2000 ms would not fit the 2500 ms period: each slot shrinks to 625 ms.
    config = updated(small(robots=4), firmware={"listen": {"share_slot_ms": 2000}})
    setup = build_mission(config, progress=False, frame_trace=100_000)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    first = _first_band_fragment_us(setup)
    record_end_us = (config.firmware.listen.first_record_ms + config.firmware.imu.record_duration_ms) * 1000
    for robot in range(4):
        slot_us = record_end_us + 200_000 + robot * 625_000
        assert slot_us <= first[(robot, 0)] <= slot_us + 105_000


def test_share_slot_zero_shares_at_once_and_the_bound_is_checked():
    config = updated(small(robots=3), firmware={"listen": {"share_slot_ms": 0}})
    setup = build_mission(config, progress=False, frame_trace=100_000)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    first = _first_band_fragment_us(setup)
    starts = [first[(robot, 0)] for robot in range(3)]
    assert max(starts) - min(starts) < 400_000  # the link's spread and floor, no slots
    from host.config import ConfigError
    from host.mission.setup import check_firmware_config

    with pytest.raises(ConfigError, match="firmware.listen.share_slot_ms"):
        check_firmware_config(updated(small(), firmware={"listen": {"share_slot_ms": 60001}}))


def test_a_radio_that_dies_while_its_record_is_queued_does_not_hang_the_robot():
    # The radio dies (MISO stuck high: every register reads 0xFF) at 4.6 s, after round 0's
    # record (3.0-4.5 s) is processed and before its slot: the outbox fails, the share phase
    # goes on, and the robot ends its mission at the collect timeout (listen.h), degraded,
    # holding its own two records; the others hold what robot 0 could share (nothing).
    from host.radio.nrf24l01 import Nrf24Faults

    config = small()
    setup = build_mission(config, progress=False)
    setup.swarm.run(until_us=4_600_000)
    setup.devices[0].radio.faults = Nrf24Faults(miso_stuck=0xFF)
    setup.swarm.run(until_us=round(config.mission.duration_s * 1e6))
    reports = [r.firmware.report() for r in setup.robots]
    assert reports[0].state == "done" and reports[0].degraded == ("radio",)
    assert reports[0].records_held == ROUNDS
    for rep in reports[1:]:
        assert rep.state == "done" and rep.records_held == ROUNDS * (len(reports) - 1)


def test_time_beacons_from_a_robot_id_are_not_taken():
    # The swarm's clock is the base station's (FW_BASE_STATION_ID): with its beacons off and a
    # node under robot id 2 beaconing every 100 ms, the robots take none.
    config = updated(small(robots=2), base_station={"beacon_period_ms": 0})
    setup = build_mission(config, progress=False)
    impostor = impostor_station(setup, node_id=2, beacon_period_us=100_000)
    setup.swarm.run(until_us=2_500_000)
    assert len(impostor.beacons_sent) >= 20
    for robot in setup.robots:
        heard = robot.firmware.comms_report().link.messages_received
        assert heard >= 20  # the beacons arrived...
        assert robot.firmware.comms_report().beacons == 0  # ...and none was taken


def test_a_position_reply_from_a_robot_id_changes_nothing():
    # Robot 0 is located by the base station; a node under robot id 2 then sends it replies
    # with another position: robot 0's band record still
    # carries where the base station put it.
    from host.binding import lib

    config = small(robots=2)
    setup = build_mission(config, progress=False)
    impostor = impostor_station(setup, node_id=2, beacon_period_us=0)
    setup.swarm.run(until_us=1_000_000)
    for seq in range(4):  # listen takes a reply of any seq
        impostor.send(0, position_reply(0, 123, 456, seq))
    setup.swarm.run(until_us=round(config.mission.duration_s * 1e6))
    records = [m for m in setup.station.messages
               if m.sender == 0 and m.fields["type"] == lib.MSG_TYPE_BAND_RECORD]
    x_m, y_m = setup.positions[0]
    assert records and impostor.replies_sent == 0
    assert all((m.fields["x_mm"], m.fields["y_mm"]) == (round(x_m * 1000), round(y_m * 1000))
               for m in records)
    assert setup.robots[0].firmware.comms_report().link.messages_received >= 4
