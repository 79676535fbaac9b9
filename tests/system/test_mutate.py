"""The mutation harness (tools/mutate.py) on a small repository of its own: a mutant the test
catches is killed, one it does not catch survives, a hang is killed by the timeout, the file is
always put back, a dirty tree and an entry that does not apply are refused by name. And the
project's own list is well formed."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MOD = 'def add(a, b):\n    return a + b\n\n\ndef first_at_least(xs, v):\n    i = 0\n    while xs[i] < v:\n        i += 1\n    return i\n'
TEST = ('from pkg.mod import add, first_at_least\n\n\ndef test_add():\n    assert add(2, 3) == 5\n\n\n'
        'def test_first():\n    assert first_at_least([1, 5, 9], 4) == 1\n')


def load():
    spec = importlib.util.spec_from_file_location("swarmfw_mutate_tool", REPO / "tools" / "mutate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


mutate = load()


def entry(id_, original, replacement, tests=("tests/test_mod.py",), file="pkg/mod.py"):
    return (f"[[mutation]]\nid = '{id_}'\nfile = '{file}'\ndescription = 'a fault'\n"
            f"original = '''{original}'''\nreplacement = '''{replacement}'''\n"
            f"tests = {json.dumps(list(tests))}\n\n")


def repo(tmp_path: Path, *entries: str) -> Path:
    root = tmp_path / "repo"
    (root / "pkg").mkdir(parents=True)
    (root / "tests").mkdir()
    (root / "tools").mkdir()
    (root / "pkg" / "__init__.py").write_text("")
    (root / "pkg" / "mod.py").write_text(MOD)
    (root / "tests" / "test_mod.py").write_text(TEST)
    (root / "tools" / "mutations.toml").write_text("".join(entries))
    run = lambda *a: subprocess.run(["git", *a], cwd=root, check=True, capture_output=True)  # noqa: E731
    run("init", "-q")
    run("-c", "user.email=t@t", "-c", "user.name=t", "add", ".")
    run("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "start")
    return root


def harness(root: Path, *args: str, capsys) -> tuple[int, dict | None, str]:
    rc = mutate.main(["--root", str(root), "--json", *args])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if out.strip() else None), err


def status(root: Path) -> str:
    return subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True,
                          text=True, check=True).stdout


def test_killed_and_survived_and_the_tree_is_clean_after(tmp_path, capsys):
    root = repo(tmp_path,
                entry("sign", "return a + b", "return a - b"),
                entry("commuted", "return a + b", "return b + a"))  # equivalent: survives
    rc, data, err = harness(root, capsys=capsys)
    assert rc == mutate.EXIT_SURVIVED, err
    by_id = {r["id"]: r for r in data["results"]}
    assert by_id["sign"]["result"] == "killed"
    assert by_id["sign"]["killed_by"] == "tests/test_mod.py::test_add"
    assert by_id["commuted"]["result"] == "survived"
    assert data["counts"] == {"killed": 1, "survived": 1, "no-build": 0, "error": 0}
    assert (root / "pkg" / "mod.py").read_text() == MOD and status(root) == ""
    assert "baseline: passed" in err


def test_a_hang_is_killed_by_the_timeout(tmp_path, capsys):
    root = repo(tmp_path, entry("hang", "        i += 1", "        i += 0", tests=("tests/test_mod.py::test_first",)))
    rc, data, _ = harness(root, "--timeout", "3", "--no-baseline", capsys=capsys)
    assert rc == mutate.EXIT_OK
    assert data["results"][0]["result"] == "killed"
    assert data["results"][0]["killed_by"] == "timeout after 3 s"
    assert (root / "pkg" / "mod.py").read_text() == MOD and status(root) == ""


def test_a_dirty_tree_is_refused_and_left_alone(tmp_path, capsys):
    root = repo(tmp_path, entry("sign", "return a + b", "return a - b"))
    (root / "pkg" / "mod.py").write_text(MOD + "# local change\n")
    rc, data, err = harness(root, capsys=capsys)
    assert rc == mutate.EXIT_ERROR and data is None
    assert "uncommitted changes" in err and "pkg/mod.py" in err
    assert (root / "pkg" / "mod.py").read_text() == MOD + "# local change\n"


@pytest.mark.parametrize("original, tests, message", [
    ("return a * b", ("tests/test_mod.py",), "no longer occurs in pkg/mod.py"),
    ("return", ("tests/test_mod.py",), "occurs 2 times in pkg/mod.py"),
    ("return a + b", ("tests/test_gone.py",), "test path tests/test_gone.py does not exist"),
])
def test_an_entry_that_does_not_apply_is_refused_by_name(tmp_path, capsys, original, tests, message):
    root = repo(tmp_path, entry("rotten", original, "x", tests=tests))
    rc, data, err = harness(root, capsys=capsys)
    assert rc == mutate.EXIT_ERROR and data is None
    assert "mutation 'rotten'" in err and message in err
    rc = mutate.main(["--root", str(root), "--list"])
    assert rc == mutate.EXIT_OK and "DOES NOT APPLY" in capsys.readouterr().out
    assert status(root) == ""


def test_selection_by_glob_and_unknown_ids(tmp_path, capsys):
    root = repo(tmp_path, entry("sign-a", "return a + b", "return a - b"),
                entry("sign-b", "return a + b", "return a * b"), entry("other", "i = 0", "i = 1"))
    chosen = mutate.select(mutate.load_mutations(root / "tools" / "mutations.toml"), ["sign-*"])
    assert [m.id for m in chosen] == ["sign-a", "sign-b"]
    rc, _, err = harness(root, "nothing-*", capsys=capsys)
    assert rc == mutate.EXIT_ERROR and "no mutation matches 'nothing-*'" in err


@pytest.mark.parametrize("text, message", [
    ("[[mutation]]\nid = 'a'\n", "missing file, description, original, replacement, tests"),
    (entry("a", "x", "x"), "replacement equals the original"),
    (entry("a", "x", "y") + entry("a", "x", "z"), "duplicate id"),
    (entry("Bad_Id", "x", "y"), "id must be lowercase"),
    (entry("a", "x", "y", tests=()), "tests must be a non-empty list"),
    ("[[mutation]]\nid = 'a'\nfile = 'f'\ndescription = 'd'\noriginal = 'x'\nreplacement = 'y'\n"
     "tests = ['t']\nspeed = 1\n", "unknown key(s) speed"),
    ("mutation = [", "not valid TOML"),
])
def test_a_malformed_list_is_refused(tmp_path, text, message):
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(mutate.HarnessError, match=message.replace("(", r"\(").replace(")", r"\)")):
        mutate.load_mutations(path)


def test_the_project_list_loads_and_covers_every_part():
    """tools/mutations.toml is well formed and covers the C kernels, the protocol, the drivers,
    the core and the Python device models, with at least 30 entries."""
    mutations = mutate.load_mutations(REPO / "tools" / "mutations.toml")
    assert len(mutations) >= 30
    parts = {m.file.split("/")[0] + "/" + m.file.split("/")[2] if m.file.startswith("firmware/")
             else m.file.split("/")[1] for m in mutations}
    assert {"firmware/dsp", "firmware/gp", "firmware/protocol", "firmware/drivers",
            "firmware/core", "sim", "radio", "mission"} <= parts


def test_every_entry_of_the_project_list_applies_to_the_code():
    """An entry whose snippet the code no longer holds stops a full harness run before its first
    mutation (issue 13: one did, unnoticed, after host/mission/summary.py changed). Changing
    code a mutation targets means updating its entry in the same commit."""
    mutations = mutate.load_mutations(REPO / "tools" / "mutations.toml")
    stale = {m.id: why for m in mutations if (why := mutate.applicability(m, REPO)) is not None}
    assert stale == {}


@pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("ninja") is None,
                    reason="needs cmake and ninja on PATH")
def test_a_build_directory_configured_by_a_cmake_that_is_gone_builds_again(tmp_path):
    """What pip leaves after `make dev`: generated build files that call the cmake of its deleted
    build environment. The harness configures the directory again and the build goes on."""
    src, build = tmp_path / "src", tmp_path / "build"
    src.mkdir()
    (src / "a.c").write_text("int a(void) { return 1; }\n")
    (src / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.20)\nproject(p LANGUAGES C)\n"
        "file(GLOB SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c)\n"
        "add_library(a SHARED ${SOURCES})\n")
    run = lambda *cmd: subprocess.run(cmd, capture_output=True, text=True, check=False)  # noqa: E731
    assert run("cmake", "-G", "Ninja", "-S", str(src), "-B", str(build)).returncode == 0
    real = mutate.cmake_cache(build)["CMAKE_COMMAND"]
    gone = str(tmp_path / "pip-build-env-x" / "bin" / "cmake")
    for path in [build / "CMakeCache.txt", *build.rglob("*.ninja")]:
        path.write_text(path.read_text().replace(real, gone))
    failed = run("cmake", "--build", str(build))
    assert failed.returncode != 0 and "not found" in failed.stdout + failed.stderr
    assert mutate.refresh_build_dir(src, build) is None
    assert Path(mutate.cmake_cache(build)["CMAKE_COMMAND"]).is_file()
    assert run("cmake", "--build", str(build)).returncode == 0
    assert mutate.refresh_build_dir(src, build) is None  # its tools exist: left alone
