"""The sweep runner: keys, streaming to runs.jsonl, resume, backends, failures, progress.

The runs are cheap functions of their spec (tests/helpers/sweep_runs.py), so what is checked
is the runner: the lines it writes, which runs it does, and what it says.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import sweep_runs
from host.experiments import (DaskCluster, InProcess, ProcessPool, Sweep, SweepError,
                              SweepInterrupted, backend_for, identity, load_runs, run_sweep,
                              spec_key)
from host.experiments.outputs import write_whole
from host.experiments.progress import SweepProgress, clock_text
from host.experiments.runs_log import RunsLog
from host.progress import Progress

DIGEST = "helpers.sweep_runs:digest"
TESTS_DIR = Path(__file__).resolve().parents[1]


def specs(n: int = 16, failing: tuple[int, ...] = (5,)) -> list[dict]:
    return [{"seed": i, "fail": i in failing, "label": f"r{i}"} for i in range(n)]


def sweep_of(out: Path, runs: list[dict], run: str = DIGEST) -> Sweep:
    return Sweep(runs=runs, run=run, out_dir=out, label="test")


def lines(out: Path) -> list[str]:
    return (out / "runs.jsonl").read_text().splitlines()


def identity_texts(out: Path) -> list[str]:
    """Each line's text up to its wall time (key, spec, result or error), sorted."""
    return sorted(line.split(', "wall_s"')[0] for line in lines(out))


def quiet(sweep: Sweep, backend=None, **kwargs):
    return run_sweep(sweep, backend, progress=False, stream=io.StringIO(), **kwargs)


def expected_result(seed: int) -> dict:
    """The helper's result, computed here from its definition."""
    spec = {"seed": seed, "fail": False, "label": f"r{seed}"}
    text = hashlib.sha256(repr(sorted(spec.items())).encode()).hexdigest()
    return {"seed": seed, "square": seed * seed, "digest": text[:12],
            "mean": sum(range(seed + 1)) / (seed + 1)}


# ---- keys --------------------------------------------------------------------------------

def test_key_is_the_documented_hash_of_the_canonical_json_or_the_explicit_key():
    spec = {"seed": 3, "case": "case01", "noise": [60e-6, 400e-6]}
    canonical = '{"case":"case01","noise":[6e-05,0.0004],"seed":3}'
    assert spec_key(spec, "run 0") == hashlib.sha256(canonical.encode()).hexdigest()[:16]
    reordered = {"noise": [60e-6, 400e-6], "seed": 3, "case": "case01"}
    assert spec_key(reordered, "run 0") == spec_key(spec, "run 0")
    assert spec_key({**spec, "seed": 4}, "run 0") != spec_key(spec, "run 0")
    assert spec_key({"key": "case01-s3", "seed": 3}, "run 0") == "case01-s3"


@pytest.mark.parametrize("runs, message", [
    ([{"seed": 1}, {"seed": 1}], "runs 0 and 1 have the same key"),
    ([{"key": "a", "seed": 1}, {"key": "a", "seed": 2}], "runs 0 and 1 have the same key 'a'"),
    ([{"key": 7}], "an explicit \"key\" is a non-empty string"),
    ([[1, 2]], "run 0: a run specification is a dict"),
    ([{"seed": float("nan")}], "run 0: not JSON"),
    ([{"seed": object()}], "run 0: not JSON"),
    ([{1: "a"}], "run 0: the names of a run specification are strings"),
])
def test_bad_sweeps_are_refused_before_anything_is_written(tmp_path, runs, message):
    with pytest.raises(SweepError, match=message):
        quiet(sweep_of(tmp_path / "out", runs))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("run, message", [
    ("helpers.sweep_runs", "expected \"package.module:function\""),
    ("helpers.no_such_module:f", "cannot import helpers.no_such_module"),
    ("helpers.sweep_runs:nothing", "has no function nothing"),
])
def test_a_bad_run_function_is_refused_before_anything_is_written(tmp_path, run, message):
    with pytest.raises(SweepError, match=message):
        quiet(sweep_of(tmp_path / "out", specs(2), run))
    assert not (tmp_path / "out").exists()


# ---- backends ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    # Worker processes, as a real cluster has (they import the run function themselves);
    # one thread each, no dashboard.
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    yield cluster
    cluster.close()


def test_every_backend_writes_the_same_lines(tmp_path, dask_cluster):
    runs = specs(24, failing=(5, 17))
    quiet(sweep_of(tmp_path / "inproc", runs), InProcess())
    quiet(sweep_of(tmp_path / "pool", runs), ProcessPool(2))
    quiet(sweep_of(tmp_path / "dask", runs), DaskCluster(dask_cluster.scheduler_address))

    reference = identity_texts(tmp_path / "inproc")
    assert len(reference) == 24
    assert identity_texts(tmp_path / "pool") == reference
    assert identity_texts(tmp_path / "dask") == reference

    records = load_runs(tmp_path / "dask")
    for run in runs:
        record = records[spec_key(run, "")]
        assert record.spec == run
        if run["fail"]:
            assert record.error == {"type": "ValueError",
                                    "message": f"run {run['seed']} fails on purpose"}
        else:
            assert record.result == expected_result(run["seed"])
        assert record.wall_s >= 0.003


def test_lines_are_complete_json_objects_in_the_documented_shape(tmp_path):
    quiet(sweep_of(tmp_path, specs(6, failing=(2,))))
    for text in lines(tmp_path):
        line = json.loads(text)
        assert list(line)[:2] == ["key", "spec"]
        if line["spec"]["fail"]:
            assert list(line) == ["key", "spec", "error", "wall_s", "traceback"]
            assert "fails on purpose" in line["traceback"]
        else:
            assert list(line) == ["key", "spec", "result", "wall_s"]
        assert identity(line) == {name: line[name] for name in line
                                  if name not in ("wall_s", "traceback")}


def test_the_pool_records_a_dead_worker_as_a_failure_of_its_run_and_goes_on(tmp_path):
    runs = specs(6, failing=()) + [{"seed": 99, "die": True}]
    summary = quiet(sweep_of(tmp_path, runs), ProcessPool(2))
    assert summary.ran == 7 and summary.failed == 1
    records = load_runs(tmp_path)
    dead = records[spec_key({"seed": 99, "die": True}, "")]
    assert dead.error["type"] == "WorkerDied"
    assert "SIGKILL" in dead.error["message"]
    assert all(r.ok for k, r in records.items() if k != dead.key)


def test_backend_flags():
    assert isinstance(backend_for(), InProcess)
    assert isinstance(backend_for(workers=1), InProcess)
    assert isinstance(backend_for(workers=3), ProcessPool)
    assert isinstance(backend_for(scheduler="tcp://127.0.0.1:8786"), DaskCluster)
    with pytest.raises(SweepError, match="exclude each other"):
        backend_for(workers=2, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(SweepError, match="at least 1"):
        backend_for(workers=0)


def test_an_unreachable_scheduler_is_an_error_and_writes_no_line(tmp_path):
    pytest.importorskip("distributed")
    with pytest.raises(SweepError, match="cannot reach the Dask scheduler"):
        quiet(sweep_of(tmp_path, specs(2)), DaskCluster("tcp://127.0.0.1:9", timeout_s=1))
    assert lines(tmp_path) == []


# ---- resume ------------------------------------------------------------------------------

def test_a_sweep_interrupted_halfway_does_only_the_missing_runs_when_started_again(tmp_path):
    runs = specs(12)
    sweep_runs.INTERRUPT_AFTER[:] = [5]
    try:
        with pytest.raises(SweepInterrupted) as stopped:
            quiet(sweep_of(tmp_path / "out", runs, "helpers.sweep_runs:interrupting"))
    finally:
        sweep_runs.INTERRUPT_AFTER.clear()
    assert isinstance(stopped.value, KeyboardInterrupt)
    assert "5 of 12 runs recorded" in str(stopped.value)
    assert len(lines(tmp_path / "out")) == 5

    summary = quiet(sweep_of(tmp_path / "out", runs))
    assert (summary.recorded_before, summary.ran) == (5, 7) and summary.complete
    quiet(sweep_of(tmp_path / "whole", runs))
    assert identity_texts(tmp_path / "out") == identity_texts(tmp_path / "whole")
    again = quiet(sweep_of(tmp_path / "out", runs))
    assert (again.recorded_before, again.ran) == (12, 0)


_CTRL_C_SWEEP = """
import sys
from host.experiments import ProcessPool, Sweep, run_sweep
runs = [{"seed": i, "sleep_ms": 40} for i in range(30)]
try:
    run_sweep(Sweep(runs, "helpers.sweep_runs:digest", sys.argv[1]), ProcessPool(2),
              progress=False)
except KeyboardInterrupt as exc:
    print(exc, file=sys.stderr)
    sys.exit(130)
"""


def test_ctrl_c_stops_a_pool_sweep_cleanly_and_it_resumes(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS_DIR),
                                                        os.environ.get("PYTHONPATH", "")])}
    # A terminal's Ctrl-C goes to the whole process group: the sweep and its workers.
    proc = subprocess.Popen([sys.executable, "-c", _CTRL_C_SWEEP, str(out)], env=env,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "runs.jsonl").exists() and len(lines(out)) >= 4:
                break
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().endswith("start it again to do the rest")
    text = (out / "runs.jsonl").read_text()
    assert text.endswith("\n")
    recorded = [json.loads(line) for line in text.splitlines()]
    assert 4 <= len(recorded) < 30

    # Started again, in this process.
    runs = [{"seed": i, "sleep_ms": 40} for i in range(30)]
    summary = quiet(sweep_of(out, runs))
    assert (summary.recorded_before, summary.ran) == (len(recorded), 30 - len(recorded))
    assert sorted(json.loads(line)["key"] for line in lines(out)) == \
        sorted(spec_key(run, "") for run in runs)


class InterruptingStream(io.StringIO):
    """A display stream at which Ctrl-C arrives on its ``at``-th write."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.writes_left = at

    def write(self, text: str) -> int:
        self.writes_left -= 1
        if self.writes_left == 0:
            raise KeyboardInterrupt
        return super().write(text)


def test_ctrl_c_on_a_dask_sweep_cancels_its_tasks(tmp_path, dask_cluster):
    runs = [{"seed": i, "sleep_ms": 30} for i in range(40)]
    # Writes: the start line, its newline, then a log line a tenth: Ctrl-C at the 2nd tenth.
    stream = InterruptingStream(at=6)
    with pytest.raises(SweepInterrupted):
        run_sweep(sweep_of(tmp_path, runs), DaskCluster(dask_cluster.scheduler_address),
                  stream=stream)
    recorded = lines(tmp_path)
    assert 8 <= len(recorded) < 40 and all(json.loads(line)["result"] for line in recorded)
    scheduler = dask_cluster.scheduler
    deadline = time.monotonic() + 10
    while scheduler.tasks and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not scheduler.tasks  # nothing left queued or running for the sweep


def test_a_line_whose_write_is_interrupted_is_cut_back_off(tmp_path, monkeypatch):
    quiet(sweep_of(tmp_path, specs(2)))
    before = (tmp_path / "runs.jsonl").read_bytes()
    real_write = os.write

    def half_then_ctrl_c(fd: int, data: bytes) -> int:
        real_write(fd, data[:len(data) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "write", half_then_ctrl_c)
    with pytest.raises(SweepInterrupted):
        quiet(sweep_of(tmp_path, specs(3)))
    monkeypatch.undo()
    assert (tmp_path / "runs.jsonl").read_bytes() == before


def test_a_truncated_last_line_is_reported_cut_off_and_its_run_done_again(tmp_path):
    runs = specs(8)
    quiet(sweep_of(tmp_path / "whole", runs))
    out = tmp_path / "out"
    quiet(sweep_of(out, runs))
    path = out / "runs.jsonl"
    text = path.read_text()
    cut = text.rstrip("\n").rfind("\n") + 1 + 20  # 20 bytes of the last line, no newline
    path.write_text(text[:cut])

    stream = io.StringIO()
    summary = run_sweep(sweep_of(out, runs), progress=False, stream=stream)
    assert "dropped an incomplete last line (20 bytes" in stream.getvalue()
    assert summary.notices and (summary.recorded_before, summary.ran) == (7, 1)
    assert identity_texts(out) == identity_texts(tmp_path / "whole")
    assert path.read_text().endswith("}\n")


def test_load_runs_ignores_an_incomplete_last_line_and_keeps_the_last_line_of_a_key(tmp_path):
    quiet(sweep_of(tmp_path, specs(3, failing=())))
    path = tmp_path / "runs.jsonl"
    first = lines(tmp_path)[0]
    newer = first.replace('"square": 0', '"square": 1')
    path.write_text(path.read_text() + newer + "\n" + '{"key": "half')
    records = load_runs(path)
    assert len(records) == 3
    assert records[json.loads(first)["key"]].result["square"] == 1


@pytest.mark.parametrize("bad, message", [
    ("not json\n", "line 2: not JSON"),
    ('{"key": "x"}\n', "line 2: not a run record"),
    ('{"key": "x", "spec": {}, "result": {}, "error": {"type": "E"}}\n', "line 2: not a run"),
    ('[1]\n', "line 2: not a run record"),
])
def test_a_damaged_line_before_the_end_is_an_error_naming_it(tmp_path, bad, message):
    runs = specs(3)
    quiet(sweep_of(tmp_path, runs))
    path = tmp_path / "runs.jsonl"
    text = path.read_text().splitlines(keepends=True)
    path.write_text(text[0] + bad + "".join(text[1:]))
    before = path.read_bytes()
    with pytest.raises(SweepError, match=message):
        quiet(sweep_of(tmp_path, runs))
    assert path.read_bytes() == before


def test_a_key_recorded_with_another_spec_is_an_error_that_says_what_differs(tmp_path):
    runs = [{"key": f"case01-{i}", "seed": i, "noise": [60e-6]} for i in range(3)]
    quiet(sweep_of(tmp_path, runs))
    before = (tmp_path / "runs.jsonl").read_bytes()
    changed = [dict(runs[0]), {**runs[1], "seed": 10, "noise": [60e-6, 400e-6]}, runs[2]]
    with pytest.raises(SweepError) as error:
        quiet(sweep_of(tmp_path, changed))
    message = str(error.value)
    assert "run 'case01-1' was recorded with another spec" in message
    assert "spec.noise has 2 items, was 1" in message
    assert "spec.seed is 10, was 1" in message
    assert (tmp_path / "runs.jsonl").read_bytes() == before

    with pytest.raises(SweepError, match=r"spec\.seed is 0\.0, was 0"):
        quiet(sweep_of(tmp_path, [{**runs[0], "seed": 0.0}]))
    with pytest.raises(SweepError, match=r"spec\.extra is new \(true\)"):
        quiet(sweep_of(tmp_path, [{**runs[0], "extra": True}]))


def test_recorded_runs_that_the_sweep_does_not_have_are_kept_and_reported(tmp_path):
    quiet(sweep_of(tmp_path, specs(4)))
    stream = io.StringIO()
    summary = run_sweep(sweep_of(tmp_path, specs(2)), progress=False, stream=stream)
    assert "2 recorded runs are not in this sweep (kept as they are)" in stream.getvalue()
    assert summary.ran == 0 and len(lines(tmp_path)) == 4


# ---- failures ----------------------------------------------------------------------------

def test_failures_are_recorded_final_and_done_again_only_when_asked(tmp_path):
    runs = specs(6, failing=(1, 4))
    first = quiet(sweep_of(tmp_path, runs))
    assert (first.ran, first.failed, first.failed_total) == (6, 2, 2)

    again = quiet(sweep_of(tmp_path, runs))
    assert (again.ran, again.recorded_before, again.failed_total) == (0, 6, 2)

    retried = quiet(sweep_of(tmp_path, runs), retry_failed=True)
    assert (retried.retried, retried.recorded_before, retried.ran) == (2, 4, 2)
    keys = [json.loads(line)["key"] for line in lines(tmp_path)]
    assert sorted(keys) == sorted(spec_key(run, "") for run in runs)  # one line a key


@pytest.mark.parametrize("run, kind, message", [
    ("helpers.sweep_runs:not_a_dict", "TypeError", "returned list, not a dict"),
    ("helpers.sweep_runs:not_json", "TypeError", "the run's result is not JSON"),
])
def test_a_result_that_is_not_a_json_object_is_a_failure(tmp_path, run, kind, message):
    quiet(sweep_of(tmp_path, specs(1), run))
    (record,) = load_runs(tmp_path).values()
    assert record.error["type"] == kind and message in record.error["message"]


def test_a_run_that_changes_its_spec_changes_nothing_recorded(tmp_path):
    runs = specs(2)
    quiet(sweep_of(tmp_path, runs, "helpers.sweep_runs:mutating"))
    assert [r.spec for r in load_runs(tmp_path).values()] == runs
    assert runs == specs(2)


# ---- the output directory ----------------------------------------------------------------

def test_an_output_directory_that_is_a_file_is_an_error_before_any_run(tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(SweepError, match="not a directory"):
        quiet(sweep_of(target, specs(2)))
    with pytest.raises(SweepError, match="cannot create the output directory"):
        quiet(sweep_of(target / "sub", specs(2)))
    (tmp_path / "out" / "runs.jsonl").mkdir(parents=True)
    with pytest.raises(SweepError, match="a directory, where the sweep writes its runs"):
        quiet(sweep_of(tmp_path / "out", specs(2)))


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="permissions do not bind root")
def test_an_output_directory_that_cannot_be_written_is_an_error_before_any_run(tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        with pytest.raises(SweepError, match="cannot write"):
            quiet(sweep_of(out, specs(2)))
    finally:
        out.chmod(0o755)


def test_a_second_sweep_on_the_same_directory_is_refused(tmp_path):
    with RunsLog(tmp_path):
        with pytest.raises(SweepError, match="another sweep is writing to this directory"):
            quiet(sweep_of(tmp_path, specs(2)))


def test_outputs_are_written_whole_or_left_as_they_were(tmp_path):
    path = tmp_path / "table.md"
    write_whole(path, "| case |\n")
    write_whole(tmp_path / "fig.png", lambda handle: handle.write(b"\x89PNG"))
    assert path.read_text() == "| case |\n" and (tmp_path / "fig.png").read_bytes() == b"\x89PNG"

    def fails_halfway(handle) -> None:
        handle.write(b"| half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_whole(path, fails_halfway)
    assert path.read_text() == "| case |\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png", "table.md"]


# ---- progress ----------------------------------------------------------------------------

class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_in_a_log_is_a_line_a_tenth_with_counts_and_times(clock):
    stream = io.StringIO()
    display = SweepProgress(20, done=4, failed=1, label="detection", stream=stream, clock=clock.seconds)
    display.update()
    for step in range(16):
        clock.advance_us(1_500_000)
        display.update(1, failed=int(step == 3))
    display.finish()
    out = stream.getvalue().splitlines()
    assert out[0] == "detection: 4/20 runs (20%), 16 left, 1 failed, elapsed 0:00, left ~?"
    assert out[1] == "detection: 6/20 runs (30%), 14 left, 1 failed, elapsed 0:03, left ~0:21"
    assert out[-1] == "detection: 20/20 runs (100%), 0 left, 2 failed, elapsed 0:24, left ~0:00"
    assert len(out) == 9  # tenths 2 .. 10


def test_progress_on_a_terminal_redraws_one_line_at_most_ten_times_a_second(clock):
    stream = Terminal()
    display = SweepProgress(3, done=0, failed=0, label="sweep", stream=stream, clock=clock.seconds)
    display.update()
    clock.now_us = 50_000
    display.update(1)           # too soon: not drawn
    clock.now_us = 700_000_000
    display.update(1, 1)
    display.update(1)           # the end is always drawn
    display.finish()
    text = stream.getvalue()
    assert text.count("\r") == 3 and text.endswith("\n") and "\n" not in text[:-1]
    draws = text[1:-1].split("\r")
    assert draws[0].startswith("sweep [..............................] 0/3 runs  3 left  "
                               "0 failed  elapsed 0:00  left ~?")
    assert draws[1] == ("sweep [####################..........] 2/3 runs  1 left  1 failed  "
                        "elapsed 11:40  left ~5:50")
    assert draws[2].startswith("sweep [##############################] 3/3 runs  0 left  "
                               "1 failed  elapsed 11:40  left ~0:00")
    assert clock_text(3725) == "1:02:05"


def test_run_sweep_reports_what_it_resumes_then_its_progress(tmp_path):
    quiet(sweep_of(tmp_path, specs(4, failing=(0,))))
    stream = io.StringIO()
    run_sweep(sweep_of(tmp_path, specs(10, failing=(0,))), stream=stream)
    out = stream.getvalue().splitlines()
    assert out[0] == (f"test: 10 runs, 4 already in {tmp_path / 'runs.jsonl'} (1 failed), "
                      "6 to do in this process")
    assert out[1].startswith("test: 4/10 runs (40%), 6 left, 1 failed, elapsed ")
    assert out[-1].startswith("test: 10/10 runs (100%), 0 left, 1 failed, elapsed ")


def test_the_mission_progress_keeps_its_format():
    stream = io.StringIO()
    progress = Progress(10_000_000, "5 robots", stream=stream)
    for now_us in (0, 2_500_000, 2_600_000, 10_000_000):
        progress.update(now_us)
    progress.finish(10_000_000)
    assert stream.getvalue().splitlines() == [
        "5 robots: 0% (sim 0.0 s)", "5 robots: 25% (sim 2.5 s)", "5 robots: 100% (sim 10.0 s)"]
