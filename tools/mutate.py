#!/usr/bin/env python3
"""Mutation testing on demand: apply one fault, rebuild if needed, run the tests that should
catch it, put the code back.

Usage (from the repository root, with the virtualenv's Python)::

    .venv/bin/python tools/mutate.py                  # every mutation of tools/mutations.toml
    .venv/bin/python tools/mutate.py 'fft-*' frag-crc-low-byte   # a subset, by id or glob
    .venv/bin/python tools/mutate.py --list           # the mutations, and whether each applies
    .venv/bin/python tools/mutate.py --json 'gp-*'    # the table as JSON on stdout

Each mutation of the data file (see docs/mutation.md) names a file, an exact snippet that must
occur exactly once in it, its replacement, the tests to run and the fault it models. For each
selected mutation the harness

1. writes the mutated file;
2. rebuilds the firmware library when the file is C (``.c`` / ``.h``): ``cmake --build`` of
   the editable install's build directory and ``cmake --install`` into the virtualenv (about a
   second; the directory is configured again first when the cmake pip configured it with is
   gone), or ``pip install -e . --no-deps`` with ``--pip`` or when that build directory or a
   cmake on PATH is missing (about 20 s);
3. runs the listed tests (``pytest -x``) with a timeout: a failing test, a crash or a timeout
   kills the mutation; all tests passing means it survived;
4. writes the original file back (always: also on an error, Ctrl-C or SIGTERM) and checks with
   git that the file is unchanged; the library is rebuilt from the clean sources before the
   next Python mutation and at the end.

It refuses to start on a tree with uncommitted changes (``git status``), and refuses a data
file whose selected entries do not apply (a snippet missing or ambiguous, a test path that does
not exist), naming the entry, so that mutations cannot rot silently. Before mutating, the
selected tests run once on the clean tree (``--no-baseline`` skips it): a kill means nothing if
the test failed already.

Exit status: 0 every mutation killed, 1 some survived (or did not build, or their tests could
not run), 2 the harness could not start (dirty tree, bad data file, failing baseline), 130
interrupted. Python 3.11 standard library only.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

EXIT_OK = 0
EXIT_SURVIVED = 1
EXIT_ERROR = 2
EXIT_INTERRUPTED = 130

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TIMEOUT_S = 300.0
C_SUFFIXES = (".c", ".h")
REQUIRED_KEYS = ("id", "file", "description", "original", "replacement", "tests")
OPTIONAL_KEYS = ("timeout_s",)
ID_RE = re.compile(r"^[a-z0-9][a-z0-9-]*$")

KILLED = "killed"
SURVIVED = "survived"
NO_BUILD = "no-build"  # the mutant does not compile: not a meaningful mutation
ERROR = "error"  # the tests could not run (pytest usage error, nothing collected)


class HarnessError(Exception):
    """The harness cannot start or must stop: one line for the user."""


class Interrupted(Exception):
    """Ctrl-C or SIGTERM."""


@dataclass(frozen=True)
class Mutation:
    id: str
    file: str
    description: str
    original: str
    replacement: str
    tests: tuple[str, ...]
    timeout_s: float | None = None

    @property
    def is_c(self) -> bool:
        return self.file.endswith(C_SUFFIXES)


@dataclass
class Result:
    id: str
    file: str
    description: str
    result: str
    killed_by: str = ""
    seconds: float = 0.0
    detail: str = ""
    tests: list[str] = field(default_factory=list)


# ---- the data file ------------------------------------------------------------------------------

def load_mutations(path: Path) -> list[Mutation]:
    """The entries of a mutation file, checked for shape (not yet for applicability)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise HarnessError(f"{path}: cannot read ({exc.strerror})") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise HarnessError(f"{path}: not valid TOML ({exc})") from exc
    entries = data.get("mutation")
    unknown = set(data) - {"mutation"}
    if unknown:
        raise HarnessError(f"{path}: unknown top-level key(s) {', '.join(sorted(unknown))}")
    if not isinstance(entries, list) or not entries:
        raise HarnessError(f"{path}: no [[mutation]] entries")
    out: list[Mutation] = []
    seen: set[str] = set()
    for n, entry in enumerate(entries, 1):
        where = f"{path.name}: mutation {n}"
        if not isinstance(entry, dict):
            raise HarnessError(f"{where}: not a table")
        if isinstance(entry.get("id"), str):
            where = f"{path.name}: mutation {entry['id']!r}"
        missing = [k for k in REQUIRED_KEYS if k not in entry]
        extra = sorted(set(entry) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
        if missing:
            raise HarnessError(f"{where}: missing {', '.join(missing)}")
        if extra:
            raise HarnessError(f"{where}: unknown key(s) {', '.join(extra)}")
        for key in ("id", "file", "description", "original", "replacement"):
            if not isinstance(entry[key], str) or not entry[key]:
                raise HarnessError(f"{where}: {key} must be a non-empty string")
        if not ID_RE.match(entry["id"]):
            raise HarnessError(f"{where}: id must be lowercase letters, digits and dashes")
        if entry["id"] in seen:
            raise HarnessError(f"{where}: duplicate id")
        seen.add(entry["id"])
        if "\n" in entry["description"].strip():
            raise HarnessError(f"{where}: description must be one line")
        if entry["original"] == entry["replacement"]:
            raise HarnessError(f"{where}: replacement equals the original")
        tests = entry["tests"]
        if (not isinstance(tests, list) or not tests
                or not all(isinstance(t, str) and t for t in tests)):
            raise HarnessError(f"{where}: tests must be a non-empty list of pytest paths or node ids")
        timeout = entry.get("timeout_s")
        if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, (int, float))
                                    or not timeout > 0):
            raise HarnessError(f"{where}: timeout_s must be a number > 0")
        out.append(Mutation(entry["id"], entry["file"], entry["description"].strip(),
                            entry["original"], entry["replacement"], tuple(tests),
                            float(timeout) if timeout is not None else None))
    return out


def select(mutations: list[Mutation], patterns: list[str]) -> list[Mutation]:
    """The mutations whose id matches any pattern (exact or glob), in file order."""
    if not patterns:
        return list(mutations)
    chosen = []
    for pattern in patterns:
        if not any(fnmatch.fnmatchcase(m.id, pattern) for m in mutations):
            raise HarnessError(f"no mutation matches {pattern!r} (see --list)")
    for m in mutations:
        if any(fnmatch.fnmatchcase(m.id, p) for p in patterns):
            chosen.append(m)
    return chosen


def applicability(m: Mutation, root: Path) -> str | None:
    """Why ``m`` cannot be applied to the tree at ``root`` now, or None."""
    path = root / m.file
    if not path.resolve().is_relative_to(root.resolve()):
        return f"{m.file} is outside the repository"
    if not path.is_file():
        return f"{m.file} does not exist"
    text = path.read_text(encoding="utf-8")
    count = text.count(m.original)
    if count == 0:
        return f"its original snippet no longer occurs in {m.file} (the code changed: fix the entry)"
    if count > 1:
        return f"its original snippet occurs {count} times in {m.file} (make it unique)"
    for test in m.tests:
        test_path = test.split("::", 1)[0]
        if not (root / test_path).exists():
            return f"test path {test_path} does not exist"
    return None


# ---- git, build, tests --------------------------------------------------------------------------

def git(root: Path, *args: str) -> str:
    try:
        proc = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise HarnessError(f"cannot run git ({exc.strerror})") from exc
    if proc.returncode != 0:
        raise HarnessError(f"git {' '.join(args)} failed: {proc.stderr.strip()}")
    return proc.stdout


def require_clean_tree(root: Path) -> None:
    status = git(root, "status", "--porcelain")
    if status.strip():
        lines = status.rstrip("\n").splitlines()
        shown = "; ".join(line.strip() for line in lines[:5]) + (" ..." if len(lines) > 5 else "")
        raise HarnessError(f"the tree has uncommitted changes ({shown}): commit or stash them first, "
                           "the harness restores files to what git has")


def file_is_clean(root: Path, rel: str) -> bool:
    return git(root, "status", "--porcelain", "--", rel).strip() == ""


class Builder:
    """Rebuilds the firmware library of the editable install the running Python uses."""

    def __init__(self, root: Path, force_pip: bool) -> None:
        self.root = root
        self.force_pip = force_pip
        self.build_dir = self._find_build_dir()
        self.site_dir = self._find_site_dir()
        self.build_dir_checked = False  # refresh_build_dir has run on build_dir

    def _find_build_dir(self) -> Path | None:
        build = self.root / "build"
        if not build.is_dir():
            return None
        for cache in sorted(build.glob("*/CMakeCache.txt")):
            d = cache.parent
            text = cache.read_text(encoding="utf-8", errors="replace")
            if "SWARMFW_SANITIZE:BOOL=ON" in text:
                continue  # the sanitizer build (make test) is not the plain venv's
            if (d / "build.ninja").exists() or (d / "Makefile").exists():
                return d
        return None

    def _find_site_dir(self) -> Path | None:
        """The directory holding ``host/binding/_swarmfw*.so`` of this Python's install."""
        probe = ("import importlib.util as u; s = u.find_spec('host.binding._swarmfw'); "
                 "print(s.origin if s else '')")
        proc = subprocess.run([sys.executable, "-c", probe], cwd=self.root, capture_output=True,
                              text=True, check=False)
        origin = proc.stdout.strip()
        if proc.returncode != 0 or not origin:
            return None
        binding = Path(origin).parent
        return binding.parent.parent if binding.name == "binding" else None

    @property
    def method(self) -> str:
        if (self.force_pip or self.build_dir is None or self.site_dir is None
                or shutil.which("cmake") is None):
            return "pip"
        return "cmake"

    def rebuild(self) -> tuple[bool, str]:
        """Build and install the library from the sources on disk; (ok, last lines of output)."""
        if self.method == "cmake":
            assert self.build_dir is not None
            if not self.build_dir_checked:
                why = refresh_build_dir(self.root, self.build_dir)
                if why is not None:
                    return False, why
                self.build_dir_checked = True
            jobs = os.environ.get("MUTATE_BUILD_JOBS", "2")
            steps = [["cmake", "--build", str(self.build_dir), "-j", jobs],
                     ["cmake", "--install", str(self.build_dir), "--prefix", str(self.site_dir)]]
        else:
            steps = [[sys.executable, "-m", "pip", "install", "-q", "-e", ".[test]", "--no-deps"]]
        for cmd in steps:
            proc = subprocess.run(cmd, cwd=self.root, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                out = (proc.stdout + proc.stderr).replace(f"{self.root}/", "").strip().splitlines()
                errors = [line.strip() for line in out if "error:" in line]
                return False, " | ".join((errors or out[-2:])[:2])[:240]
        return True, ""


def cmake_cache(build_dir: Path) -> dict[str, str]:
    """The entries of ``build_dir/CMakeCache.txt``, name -> value (types dropped)."""
    entries: dict[str, str] = {}
    text = (build_dir / "CMakeCache.txt").read_text(encoding="utf-8", errors="replace")
    for line in text.splitlines():
        m = re.match(r"^([A-Za-z_][A-Za-z0-9_.+-]*):[A-Z]+=(.*)$", line)
        if m:
            entries[m.group(1)] = m.group(2)
    return entries


def refresh_build_dir(source_dir: Path, build_dir: Path) -> str | None:
    """Makes ``build_dir`` buildable by the cmake on PATH; None, or why it cannot.

    pip builds the editable install in an isolated environment that it deletes afterwards, and
    the generated build files call the cmake (and maybe the ninja) that configured them, so after
    a plain ``make dev`` every ``cmake --build`` there fails with "cmake: not found". Configuring
    again with the cmake on PATH keeps every setting of the cache and rewrites those paths; the
    build then goes on incrementally. A build directory whose tools exist is left alone.
    """
    entries = cmake_cache(build_dir)
    configured_by = entries.get("CMAKE_COMMAND", "")
    make_program = entries.get("CMAKE_MAKE_PROGRAM", "")
    tools_exist = (configured_by and Path(configured_by).is_file()
                   and (not make_program or Path(make_program).is_file()))
    if tools_exist:
        return None
    cmake = shutil.which("cmake")
    if cmake is None:
        return f"{build_dir.name} was configured by a cmake that is gone and none is on PATH (use --pip)"
    cmd = [cmake, "-S", str(source_dir), "-B", str(build_dir)]
    if make_program and not Path(make_program).is_file():
        program = shutil.which(Path(make_program).name)
        if program is None:
            return f"{build_dir.name} needs {Path(make_program).name}, which is gone and not on PATH (use --pip)"
        cmd.append(f"-DCMAKE_MAKE_PROGRAM={program}")
    proc = subprocess.run(cmd, cwd=source_dir, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        out = (proc.stdout + proc.stderr).strip().splitlines()
        return f"configuring {build_dir.name} again failed: {' | '.join(out[-2:])[:200]} (use --pip)"
    return None


_FAILED_RE = re.compile(r"^(FAILED|ERROR) (\S+)")


def run_tests(root: Path, tests: tuple[str, ...], timeout_s: float) -> tuple[str, str, str]:
    """Runs pytest on ``tests``; (outcome, first failing test or reason, detail).

    outcome: "pass", "fail", "timeout", "crash" (killed by a signal) or "error" (pytest could not
    run them: a usage error, nothing collected).
    """
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-o", "addopts=",
           "-rfE", "--tb=line", *tests]
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")  # never cache a mutant's bytecode
    proc = subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        return "timeout", f"timeout after {timeout_s:.0f} s", ""
    except BaseException:
        _kill_group(proc)
        raise
    lines = out.splitlines()
    failed = next((m.group(2) for m in map(_FAILED_RE.match, lines) if m), "")
    tail = lines[-1].strip() if lines else ""
    rc = proc.returncode
    if rc == 0:
        return "pass", "", tail
    if rc < 0:
        return "crash", f"crashed ({signal.Signals(-rc).name})", tail
    if rc in (1, 2, 3):  # tests failed; collection error (e.g. the mutant does not import)
        if not failed:
            errors = [line for line in lines if line.startswith(("E ", "ERROR"))]
            failed = errors[0][:120] if errors else f"pytest exit {rc}"
        return "fail", failed, tail
    return "error", f"pytest exit {rc}: {tail}", tail


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


# ---- the run ------------------------------------------------------------------------------------

class Harness:
    def __init__(self, root: Path, builder: Builder, default_timeout_s: float,
                 log: Callable[[str], None]) -> None:
        self.root = root
        self.builder = builder
        self.default_timeout_s = default_timeout_s
        self.log = log
        self.library_dirty = False  # the installed library was built from mutated sources

    def library_hash(self) -> str:
        """sha256 of the installed libswarmfw.so ("" if not found): builds are reproducible."""
        import hashlib
        site = self.builder.site_dir
        lib = site / "host" / "binding" / "libswarmfw.so" if site is not None else None
        return hashlib.sha256(lib.read_bytes()).hexdigest() if lib and lib.is_file() else ""

    def restore_library(self) -> None:
        if not self.library_dirty:
            return
        self.log("rebuilding the firmware library from the clean sources ...")
        ok, why = self.builder.rebuild()
        if not ok:
            raise HarnessError(f"the clean sources do not build ({why}); the installed library is "
                               "a mutant's: rebuild it by hand (pip install -e . --no-deps)")
        self.library_dirty = False

    def run_one(self, m: Mutation) -> Result:
        result = Result(m.id, m.file, m.description, ERROR, tests=list(m.tests))
        path = self.root / m.file
        original_bytes = path.read_bytes()
        stat = path.stat()
        text = original_bytes.decode("utf-8")
        if text.count(m.original) != 1:
            result.detail = "the snippet does not occur exactly once"
            return result
        if not m.is_c:
            self.restore_library()  # a Python mutant runs against the clean library
        t0 = time.monotonic()
        try:
            path.write_bytes(text.replace(m.original, m.replacement, 1).encode("utf-8"))
            if m.is_c:
                self.library_dirty = True
                ok, why = self.builder.rebuild()
                if not ok:
                    result.result = NO_BUILD
                    result.detail = why
                    return result
            timeout = m.timeout_s or self.default_timeout_s
            outcome, by, detail = run_tests(self.root, m.tests, timeout)
            result.detail = detail
            if outcome == "pass":
                result.result = SURVIVED
            elif outcome == "error":
                result.result = ERROR
                result.killed_by = by
            else:
                result.result = KILLED
                result.killed_by = by
            return result
        finally:
            result.seconds = round(time.monotonic() - t0, 1)
            path.write_bytes(original_bytes)
            if not m.is_c:
                # the same mtime as before: bytecode caches of the original stay valid
                os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
            if not file_is_clean(self.root, m.file):
                raise HarnessError(f"{m.file} differs from git after restoring it: check it by hand")


def format_table(results: list[Result]) -> str:
    head = ("id", "file", "description", "result", "killed by (or note)", "s")
    rows = [(r.id, r.file, r.description, r.result, r.killed_by or r.detail, f"{r.seconds:.1f}")
            for r in results]
    widths = [max(len(head[i]), *(len(row[i]) for row in rows)) if rows else len(head[i])
              for i in range(len(head))]
    def line(cells: tuple[str, ...]) -> str:
        return "  ".join(c.ljust(w) if i < len(cells) - 1 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
    out = [line(head), line(tuple("-" * w for w in widths))]
    out += [line(row) for row in rows]
    return "\n".join(out)


def summary_counts(results: list[Result]) -> dict[str, int]:
    counts = {KILLED: 0, SURVIVED: 0, NO_BUILD: 0, ERROR: 0}
    for r in results:
        counts[r.result] += 1
    return counts


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="Apply mutations one at a time and run the tests that "
                                "should catch them (docs/mutation.md).")
    p.add_argument("patterns", nargs="*", metavar="ID",
                   help="mutation ids or globs ('fft-*'); default: all")
    p.add_argument("--file", type=Path, default=None,
                   help="the mutation list (TOML; default tools/mutations.toml of the repository)")
    p.add_argument("--root", type=Path, default=ROOT,
                   help="the repository (default: the one this script is in)")
    p.add_argument("--list", action="store_true", help="list the mutations and whether they apply")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S,
                   help="seconds per test run unless the entry sets timeout_s (default 300)")
    p.add_argument("--pip", action="store_true",
                   help="rebuild with pip install -e . --no-deps instead of cmake (slower)")
    p.add_argument("--no-baseline", action="store_true",
                   help="do not run the selected tests on the clean tree first")
    args = p.parse_args(argv)
    if not args.timeout > 0:
        p.error("--timeout must be > 0")
    args.root = args.root.resolve()
    if args.file is None:
        args.file = args.root / "tools" / "mutations.toml"
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    root = args.root

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    def on_sigterm(signum: int, frame: object) -> None:
        raise Interrupted()

    try:
        mutations = load_mutations(args.file)
        chosen = select(mutations, args.patterns)
        if args.list:
            for m in chosen:
                why = applicability(m, root)
                state = "ok" if why is None else f"DOES NOT APPLY: {why}"
                print(f"{m.id:<34} {m.file:<44} {state}\n    {m.description}\n    tests: "
                      + " ".join(m.tests))
            return EXIT_OK
        problems = [(m.id, why) for m in chosen if (why := applicability(m, root)) is not None]
        if problems:
            raise HarnessError("; ".join(f"mutation {i!r}: {why}" for i, why in problems))
        require_clean_tree(root)
    except HarnessError as exc:
        log(f"mutate: {exc}")
        return EXIT_ERROR

    signal.signal(signal.SIGTERM, on_sigterm)
    builder = Builder(root, args.pip)
    harness = Harness(root, builder, args.timeout, log)
    results: list[Result] = []
    t_start = time.monotonic()
    interrupted = False
    where = f" in {builder.build_dir.relative_to(root)}" if builder.method == "cmake" and builder.build_dir else ""
    log(f"mutate: {len(chosen)} mutation(s), rebuilds with {builder.method}{where}")
    clean_hash = ""
    try:
        if any(m.is_c for m in chosen):
            # the library must be the clean sources' before anything runs against it
            harness.library_dirty = True
            harness.restore_library()
            clean_hash = harness.library_hash()
        if not args.no_baseline:
            tests = tuple(dict.fromkeys(t for m in chosen for t in m.tests))
            log(f"baseline: {len(tests)} test selection(s) on the clean tree ...")
            t0 = time.monotonic()
            outcome, by, detail = run_tests(root, tests, max(args.timeout, 900.0))
            if outcome != "pass":
                raise HarnessError(f"the tests fail on the clean tree ({outcome}: {by or detail}); "
                                   "a kill would mean nothing")
            log(f"baseline: passed in {time.monotonic() - t0:.0f} s")
        for n, m in enumerate(chosen, 1):
            r = harness.run_one(m)
            results.append(r)
            log(f"[{n}/{len(chosen)}] {m.id}: {r.result}"
                + (f" by {r.killed_by}" if r.killed_by else (f" ({r.detail})" if r.detail else ""))
                + f" ({r.seconds:.1f} s)")
    except Interrupted:
        interrupted = True
    except KeyboardInterrupt:
        interrupted = True
    except HarnessError as exc:
        log(f"mutate: {exc}")
        return EXIT_ERROR
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        try:
            harness.restore_library()
        except HarnessError as exc:
            log(f"mutate: {exc}")
            return EXIT_ERROR
        if clean_hash and harness.library_hash() != clean_hash:
            log("mutate: the installed library differs from the clean build made before the run: "
                "rebuild it (pip install -e . --no-deps)")
            return EXIT_ERROR
        status = git(root, "status", "--porcelain")
        if status.strip():
            log(f"mutate: the tree is not clean after the run:\n{status}")
            return EXIT_ERROR
    total = time.monotonic() - t_start
    counts = summary_counts(results)
    if args.json:
        print(json.dumps({"results": [asdict(r) for r in results], "counts": counts,
                          "total_seconds": round(total, 1), "interrupted": interrupted,
                          "rebuild": builder.method}, indent=2))
    else:
        print(format_table(results))
        print(f"\n{counts[KILLED]} killed, {counts[SURVIVED]} survived, {counts[NO_BUILD]} did not "
              f"build, {counts[ERROR]} could not run; {len(results)} of {len(chosen)} in "
              f"{total:.0f} s" + (" (interrupted)" if interrupted else ""))
    if interrupted:
        log("mutate: interrupted; every file is restored")
        return EXIT_INTERRUPTED
    return EXIT_OK if counts[KILLED] == len(results) else EXIT_SURVIVED


if __name__ == "__main__":
    sys.exit(main())
