"""Where robots start: default points that follow the plate, checked points, random points that
keep apart, a warning for a robot on a clamp; `config show` checks them as `run` does."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from host.cli import main
from host.config import Config, ConfigError, MissionConfig
from host.mission.setup import build_mission
from host.mission.positions import PositionWarning, robot_positions
from host.sim.plate import Scenario


def _config(**mission) -> Config:
    return Config(mission=MissionConfig(**mission))


def test_the_default_points_follow_the_plates_size():
    # On a 0.5 m x 0.4 m plate the paper's points would be off the plate; the defaults scale.
    xy = robot_positions(_config(robots=5), (0.5, 0.4))
    np.testing.assert_allclose(xy, [(0.25, 0.02), (0.125, 0.12), (0.375, 0.12), (0.15, 0.3),
                                    (0.35, 0.28)], rtol=1e-12)
    assert robot_positions(_config(robots=5), (1.0, 1.0))[0] == (0.5, 0.02)


def test_a_point_off_the_plate_or_two_robots_on_each_other_are_refused():
    with pytest.raises(ConfigError, match=r"mission.positions_m\[1\]: \[1.2, 0.5\] is off the"):
        robot_positions(_config(robots=2, positions_m=((0.5, 0.5), (1.2, 0.5))), (1.0, 1.0))
    with pytest.raises(ConfigError, match=r"positions_m\[0\] and mission.positions_m\[2\]: the robots "
                                          r"stand 30 mm apart"):
        robot_positions(_config(robots=3, positions_m=((0.5, 0.5), (0.2, 0.2), (0.53, 0.5))),
                        (1.0, 1.0))


def test_random_robots_keep_their_circumcircles_apart_so_any_headings_fit():
    xy = np.array(robot_positions(_config(robots=60), (1.0, 1.0)))
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    # a 60 mm x 40 mm body turns within a circle of radius hypot(30, 20) mm = 36.1 mm
    assert d[np.triu_indices(len(xy), 1)].min() >= 2 * 0.03606 + 0.010
    with pytest.raises(ConfigError, match="no room for robot"):
        robot_positions(_config(robots=100), (0.3, 0.3))


@pytest.mark.parametrize("robots,seed", [(40, 0), (40, 2), (60, 1)])
def test_large_swarms_on_random_points_all_find_room_in_the_world(robots, seed):
    # A regression: random points a body width apart put two 60 mm bodies on each other.
    setup = build_mission(_config(robots=robots, seed=seed), progress=False)
    assert len(setup.robots) == robots


def test_a_swarm_the_plate_cannot_hold_at_random_is_refused_by_name():
    # 100 circles of 82 mm cover 0.53 m2 of the 0.81 m2 open to random points: beyond what
    # random sequential placement reaches (about 55 %).
    with pytest.raises(ConfigError, match=r"^mission.robots: no room for robot \d+ on the plate"):
        build_mission(_config(robots=100), progress=False)


def test_a_robot_on_a_clamped_edge_is_warned_about():
    edges = Scenario.default().plate.edges  # x0 and x1 clamped, y0 and y1 free
    with pytest.warns(PositionWarning, match=r"robot 1 at \(0.995, 0.500\) m stands on the clamped edge x1"):
        robot_positions(_config(robots=2, positions_m=((0.5, 0.5), (0.995, 0.5))), (1.0, 1.0), edges)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PositionWarning)
        robot_positions(_config(robots=1, positions_m=((0.5, 0.005),)), (1.0, 1.0), edges)  # free


def test_config_show_checks_like_run(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[firmware.bands]\ncentre_mhz = [0, 90000]\n")
    assert main(["config", "show", "--config", str(bad)]) == 2
    assert "firmware.bands.centre_mhz: (0, 90000) is out of range" in capsys.readouterr().err
    crowded = tmp_path / "crowded.toml"
    crowded.write_text("[mission]\nrobots = 2\npositions_m = [[0.5, 0.5], [0.51, 0.5]]\n")
    assert main(["config", "show", "--config", str(crowded)]) == 2
    assert "bodies overlap" in capsys.readouterr().err
    small = tmp_path / "small.json"
    small.write_text('{"plate": {"size_m": [0.4, 0.4], "thickness_m": 0.003, "elements": [40, 40]}}')
    far = tmp_path / "far.toml"
    far.write_text("[mission]\nrobots = 1\npositions_m = [[0.7, 0.2]]\n")
    assert main(["config", "show", "--config", str(far)]) == 0  # fine on the paper's plate
    capsys.readouterr()
    assert main(["config", "show", "--config", str(far), "--scenario", str(small)]) == 2
    assert "is off the 0.4 m x 0.4 m plate" in capsys.readouterr().err


def test_a_clamp_warning_is_one_line_on_the_command_line(tmp_path, capsys):
    path = tmp_path / "clamp.toml"
    path.write_text("[mission]\nrobots = 1\npositions_m = [[0.005, 0.5]]\n")
    assert main(["config", "show", "--config", str(path)]) == 0
    err = capsys.readouterr().err
    assert err == ("swarm-emu: warning: robot 0 at (0.005, 0.500) m stands on the clamped edge x0: "
                   "the plate does not move there\n")
