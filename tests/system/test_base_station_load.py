"""The base station under load: more position requests at once than its link's outbox holds
(40 robots asking in the same instant) are answered as far as the outbox takes them, the rest
dropped and counted (each robot asks again), instead of stopping the run."""

from __future__ import annotations

from host.binding import lib
from host.radio import Nrf24l01, PointToPointMedium
from host.radio.base_station import BaseStation, BaseStationConfig
from host.sim.kernel import Scheduler


def test_requests_beyond_the_outbox_are_dropped_and_counted():
    s = Scheduler()
    medium = PointToPointMedium(s, rng=1)
    station = BaseStation(s, Nrf24l01(s, medium, name="base"), lambda robot, t: (0.5, 0.5, 0.0),
                          BaseStationConfig(beacon_period_us=0))
    station.start()
    s.run(5000)
    asked = lib.LINK_OUTBOX_ENTRIES + 4
    for robot in range(asked):
        station._reply_position(robot, seq=robot, now=s.now_us)
    assert station.replies_sent == lib.LINK_OUTBOX_ENTRIES
    assert station.replies_dropped == asked - lib.LINK_OUTBOX_ENTRIES
    s.run(s.now_us + 200_000)  # the replies go out (to nobody listening) and free the outbox
    station._reply_position(0, seq=99, now=s.now_us)
    assert station.replies_sent == lib.LINK_OUTBOX_ENTRIES + 1
