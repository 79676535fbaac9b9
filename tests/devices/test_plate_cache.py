"""The plate model's mode cache: damaged files, failed writes, and a key that follows the code."""

from __future__ import annotations

import errno
import os
import warnings

import numpy as np
import pytest

from host.sim.plate import CacheWarning, PlateSpec, Scenario, solve_modes
from host.sim.plate import modes as plate_modes

SMALL = Scenario(plate=PlateSpec(elements=(6, 6)))
N_MODES = 4


def cache_files(directory):
    return sorted(p.name for p in directory.iterdir())


@pytest.fixture
def cached(tmp_path):
    """A cache directory holding one good solve of SMALL, and that solve."""
    modes = solve_modes(SMALL, N_MODES, cache_dir=tmp_path)
    (path,) = tmp_path.glob("plate-modes-*.npz")
    return tmp_path, path, modes


def assert_same(a, b):
    assert np.array_equal(a.frequencies_hz, b.frequencies_hz)
    assert np.array_equal(a.shapes, b.shapes)
    assert np.array_equal(a.participation, b.participation)


def truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def garbage(path):
    path.write_bytes(b"this is not a numpy archive\n" * 10)


def empty(path):
    path.write_bytes(b"")


def wrong_shapes(path):
    with np.load(path) as data:
        arrays = dict(data)
    arrays["shapes"] = arrays["shapes"][:-4]
    np.savez(path, **arrays)


@pytest.mark.parametrize("damage", [truncate, garbage, empty, wrong_shapes])
def test_a_damaged_cache_file_is_reported_by_name_removed_and_solved_again(cached, damage):
    directory, path, good = cached
    damage(path)
    messages: list[str] = []
    with pytest.warns(CacheWarning, match=f"damaged cache file {path}.*removed it, solving again"):
        again = solve_modes(SMALL, N_MODES, cache_dir=directory, progress=messages.append)
    assert_same(again, good)
    # Told once, as the warning: the progress lines go on with the solve.
    assert not any("damaged" in m for m in messages)
    assert any("solving" in m for m in messages)
    # The new solve replaced the damaged file; the next run loads it without a word.
    assert cache_files(directory) == [path.name]
    messages.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        third = solve_modes(SMALL, N_MODES, cache_dir=directory, progress=messages.append)
    assert_same(third, good)
    assert messages == [f"plate modes: loaded from cache {path}"]


def test_a_file_with_the_name_but_not_the_key_is_solved_again_without_alarm(cached):
    directory, path, good = cached
    np.savez(path, key=np.array("another plate"))
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        assert_same(solve_modes(SMALL, N_MODES, cache_dir=directory), good)


def test_an_archive_missing_arrays_counts_as_damaged(cached):
    directory, path, good = cached
    with np.load(path) as data:
        key = str(data["key"])
    np.savez(path, key=np.array(key), frequencies_hz=np.zeros(N_MODES))
    with pytest.warns(CacheWarning, match="damaged cache file"):
        assert_same(solve_modes(SMALL, N_MODES, cache_dir=directory), good)


def test_a_failed_write_warns_and_leaves_no_temporary_file(tmp_path, monkeypatch):
    def disk_full(handle, **arrays):
        handle.write(b"PK\x03\x04 half an archive")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(plate_modes.np, "savez", disk_full)
    with pytest.warns(CacheWarning, match="cannot write cache file .*No space left on device"):
        modes = solve_modes(SMALL, N_MODES, cache_dir=tmp_path)
    assert modes.n_modes == N_MODES
    assert cache_files(tmp_path) == []


def test_a_cache_directory_that_is_a_file_warns_and_the_solve_goes_on(tmp_path):
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("x")
    with pytest.warns(CacheWarning, match="cannot write cache file"):
        modes = solve_modes(SMALL, N_MODES, cache_dir=blocker)
    assert modes.n_modes == N_MODES
    assert blocker.read_text() == "x" and cache_files(tmp_path) == ["not-a-directory"]


def test_the_key_covers_the_solvers_source_files(tmp_path, monkeypatch):
    # The solver is the element (fem.py) and the solve (modes.py); their bytes are hashed.
    names = {p.name for p in plate_modes.SOLVER_SOURCES}
    assert {"fem.py", "modes.py"} <= names
    key = plate_modes.modes_key(SMALL, N_MODES)
    copies = []
    for source in plate_modes.SOLVER_SOURCES:
        copy = tmp_path / source.name
        copy.write_bytes(source.read_bytes())
        copies.append(copy)
    monkeypatch.setattr(plate_modes, "SOLVER_SOURCES", tuple(copies))
    assert plate_modes.modes_key(SMALL, N_MODES) == key  # same code, same key
    for copy in copies:
        original = copy.read_bytes()
        copy.write_bytes(original + b"\n# an edit\n")
        plate_modes._code_digest.cache_clear()
        assert plate_modes.modes_key(SMALL, N_MODES) != key, copy.name
        copy.write_bytes(original)
        plate_modes._code_digest.cache_clear()
    assert plate_modes.modes_key(SMALL, N_MODES) == key


def test_a_changed_solver_does_not_read_the_old_cache(cached, monkeypatch):
    directory, path, _ = cached
    monkeypatch.setattr(plate_modes, "solver_digest", lambda: "another solver")
    messages: list[str] = []
    solve_modes(SMALL, N_MODES, cache_dir=directory, progress=messages.append)
    assert any("solving" in m for m in messages)
    assert len(cache_files(directory)) == 2 and path.name in cache_files(directory)
