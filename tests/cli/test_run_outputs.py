"""`swarm-emu run` and the files around it: output paths refused before any work, metrics.json
and the recording written whole (an earlier file replaced whole, or left as it was when the
write fails), the plate cache in `--cache-dir`, the cache's warnings under `--quiet`, and
`--log`'s firmware lines with their simulated time."""

from __future__ import annotations

import json
import os
import re
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from host.cli import main

# A heartbeat run of one robot on a coarse plate: the plate solves in a blink, the run in less.
SMALL_PLATE = {"plate": {"elements": [12, 12]}}
HEARTBEAT = ["run", "--mission", "heartbeat", "--robots", "1", "--duration", "0.5"]


@pytest.fixture
def small_plate(tmp_path) -> Path:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL_PLATE))
    return path


def only_file(directory: Path) -> Path:
    (path,) = directory.iterdir()
    return path


# ---- output paths, before the run ----------------------------------------------------------------

def _file(tmp_path: Path) -> Path:
    path = tmp_path / "afile"
    path.write_text("an earlier file\n")
    return path


@pytest.mark.parametrize("flag, target, message", [
    ("--out", lambda t: _file(t), "--out {p} is a file, not a directory"),
    ("--out", lambda t: _file(t) / "sub", "--out {p} lies below the file {t}/afile"),
    ("--rrd", lambda t: t, "--rrd {p} is a directory"),
    ("--rrd", lambda t: _file(t) / "run.rrd", "--rrd {p} lies below the file {t}/afile"),
])
def test_an_output_path_that_cannot_be_written_is_refused_before_any_work(tmp_path, capsys, flag,
                                                                          target, message):
    """Without --quiet, a run that started would print the plate's and the progress's lines: the
    one error line and the empty stdout show nothing ran. The file in the way is untouched."""
    path = target(tmp_path)
    assert main(["run", flag, str(path)]) == 2
    out, err = capsys.readouterr()
    assert err.splitlines() == [f"swarm-emu: error: {message.format(p=path, t=tmp_path)}"]
    assert out == ""
    assert all(p.read_text() == "an earlier file\n" for p in tmp_path.rglob("afile"))


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="permissions do not bind root")
def test_an_out_in_a_directory_that_cannot_be_written_is_refused_before_any_work(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    try:
        assert main(["run", "--out", str(locked / "out")]) == 2
    finally:
        locked.chmod(0o700)
    out, err = capsys.readouterr()
    assert err.splitlines() == [f"swarm-emu: error: --out {locked / 'out'}: {locked} is not writable"]
    assert out == "" and list(locked.iterdir()) == []


# ---- outputs written whole ------------------------------------------------------------------------

def test_a_failed_metrics_write_leaves_the_earlier_file_as_it_was(tmp_path, small_plate):
    """The write itself fails (a file size limit: EFBIG, as a full disk gives ENOSPC): exit 2
    with the reason, the earlier metrics.json byte for byte, no temporary file beside it."""
    out = tmp_path / "out"
    out.mkdir()
    earlier = b'{"an": "earlier run"}\n'
    (out / "metrics.json").write_bytes(earlier)

    def limit_file_size() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (len(earlier) + 100, len(earlier) + 100))

    proc = subprocess.run(
        [sys.executable, "-m", "host.cli", *HEARTBEAT, "--scenario", str(small_plate), "--quiet",
         "--cache-dir", str(tmp_path / "cache"), "--out", str(out)],
        capture_output=True, text=True, preexec_fn=limit_file_size, timeout=120,
        env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines()[-1].startswith("swarm-emu: error: cannot write the results: ")
    assert "File too large" in proc.stderr.splitlines()[-1]
    assert "Traceback" not in proc.stderr
    assert (out / "metrics.json").read_bytes() == earlier
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]


# ---- the plate cache ------------------------------------------------------------------------------

def test_run_caches_the_plate_in_its_cache_dir_and_reads_it_back(tmp_path, capsys, small_plate,
                                                               plate_cache):
    cache = tmp_path / "fresh" / "cache"  # made by the run
    args = [*HEARTBEAT, "--scenario", str(small_plate), "--cache-dir", str(cache)]
    assert main(args) == 0
    first_out, first_err = capsys.readouterr()
    cached = only_file(cache)
    assert re.fullmatch(r"plate-modes-[0-9a-f]+\.npz", cached.name)
    assert "plate modes: solving" in first_err
    assert not (plate_cache / cached.name).exists()  # not the default cache ($SWARM_EMU_CACHE)
    assert main(args) == 0
    second_out, second_err = capsys.readouterr()
    assert f"plate modes: loaded from cache {cached}" in second_err
    assert "solving" not in second_err
    same = lambda text: [line for line in text.splitlines() if not line.startswith("wall time")]  # noqa: E731
    assert same(second_out) == same(first_out)


def test_the_caches_warnings_reach_stderr_under_quiet_one_line_each(tmp_path, capsys, small_plate):
    """--quiet silences the progress and nothing else: a damaged cache file and a cache that
    cannot be written are each one warning line, printed once with or without --quiet."""
    cache = tmp_path / "cache"
    args = [*HEARTBEAT, "--scenario", str(small_plate), "--cache-dir", str(cache)]
    assert main([*args, "--quiet"]) == 0
    assert capsys.readouterr().err == ""  # quiet: no progress
    cached = only_file(cache)
    for quiet in (["--quiet"], []):
        cached.write_bytes(cached.read_bytes()[:200])  # truncated
        assert main([*args, *quiet]) == 0
        err = capsys.readouterr().err.splitlines()
        warnings = [line for line in err if "warning" in line]
        assert len(warnings) == 1, err
        assert re.fullmatch(rf"swarm-emu: warning: plate modes: damaged cache file {re.escape(str(cached))} "
                            r"\(.+\); removed it, solving again", warnings[0])
        assert err == warnings if quiet else len(err) > 1
    blocker = tmp_path / "afile"
    blocker.write_text("")
    assert main([*HEARTBEAT, "--scenario", str(small_plate), "--cache-dir", str(blocker / "cache"),
                 "--quiet"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"swarm-emu: warning: plate modes: cannot write cache file {blocker / 'cache'}/")
    assert err[0].endswith("; the result is not cached")


# ---- the firmware's log ---------------------------------------------------------------------------

def test_log_prints_every_firmware_line_with_its_simulated_time(capsys):
    """Against the log the robots' hardware keeps in the same run, built again from the same
    configuration (same seed, same lines): each line once, in simulated-time order, its time in
    seconds with microsecond digits."""
    from host.config import Config, FirmwareConfig, MissionConfig
    from host.mission.setup import build_mission

    assert main(["run", "--mission", "heartbeat", "--robots", "2", "--duration", "0.5", "--quiet",
                 "--log"]) == 0
    err = capsys.readouterr().err.splitlines()
    setup = build_mission(Config(mission=MissionConfig(robots=2, duration_s=0.5),
                                 firmware=FirmwareConfig(mission="heartbeat")), progress=False)
    setup.swarm.run(500_000)
    line_re = re.compile(r"^\[ *(\d+\.\d{6}) s\] robot ([01]) (.+)$")
    parsed = [line_re.match(line) for line in err]
    assert all(parsed), err
    times = [float(m.group(1)) for m in parsed]
    assert times == sorted(times) and 0 < times[0] and times[-1] <= 0.5
    for robot in (0, 1):
        log = setup.devices[robot].hardware.log
        assert len(log) > 0
        got = [(m.group(1), m.group(3)) for m in parsed if m.group(2) == str(robot)]
        assert got == [(f"{line.time_us / 1e6:.6f}", line.text) for line in log]
