"""tuner.files: atomic files with the umask's modes, stable digests, output locations checked
before anything runs, and output folders replaced as a whole or not at all."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
import subprocess
import sys
import time
import unicodedata
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tuner import files, names, settings
from tuner.errors import SpecError

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def umask(mask: int):
    previous = os.umask(mask)
    try:
        yield
    finally:
        os.umask(previous)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002, 0o027])
def test_written_files_and_staging_folders_get_the_modes_the_umask_asks_for(tmp_path, mask):
    with umask(mask):
        written = files.write_text(tmp_path / "sub" / "a.json", "{}\n")
        with files.replace_folder(tmp_path / "out") as staging:
            files.write_text(staging / "b.txt", "b\n")
        # What open() and mkdir() give under the same umask.
        (tmp_path / "reference").mkdir()
        with open(tmp_path / "reference.txt", "w") as stream:
            stream.write("x")
    assert mode(written) == 0o666 & ~mask == mode(tmp_path / "reference.txt")
    assert mode(tmp_path / "out" / "b.txt") == 0o666 & ~mask
    assert mode(tmp_path / "out") == 0o777 & ~mask == mode(tmp_path / "reference")


def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = files.write_text(tmp_path / "a.txt", "old\n")

    def interrupted(handle, mode):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fchmod", interrupted)
    with pytest.raises(KeyboardInterrupt):
        files.write_text(path, "new\n")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_the_digest_of_plain_data_is_the_sha256_of_its_sorted_compact_json():
    # A batch's task ids (tuner.runs.plans.Task.id) were this hash: they stay what they were.
    data = {"b": [1, 2.5, None], "a": {"y": "z", "x": True}}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    assert files.digest(data) == hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.processes
def test_the_digest_of_a_loop_is_the_same_in_every_process_and_moves_with_its_spec():
    # A loop holds frozensets (an expression's parameter names), whose order varies with the
    # string hash seed: the digest must not.
    script = (
        "from tuner import api, files; "
        "p = api.load('problems/manipulator.toml'); print(files.digest(p.loop('joint1')))"
    )
    digests = {
        subprocess.run(
            [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True,
            env={**os.environ, "PYTHONHASHSEED": seed},
        ).stdout.strip()
        for seed in ("1", "2", "3")
    }  # fmt: skip
    assert len(digests) == 1
    from tuner import api

    problem = api.load(ROOT / "problems" / "manipulator.toml")
    assert digests == {files.digest(problem.loop("joint1"))}
    assert files.digest(problem.loop("joint2")) not in digests
    with pytest.raises(TypeError, match="cannot digest a object"):
        files.digest({"x": object()})


def test_check_writable_refuses_the_wrong_kind_and_creates_nothing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(SpecError, match=r"file: --out: is a file, expected a folder"):
        files.check_writable(blocker, "--out", folder=True)
    with pytest.raises(SpecError, match=r"folder: --out: is a folder, expected a file"):
        files.check_writable(folder, "--out")
    with pytest.raises(SpecError, match=r"cannot create a folder here, .*file is a file"):
        files.check_writable(blocker / "a" / "b", "--plot", folder=True)
    deep = tmp_path / "new" / "deeper" / "x.json"
    assert files.check_writable(deep, "--out") == deep
    assert files.check_writable(blocker, "--out") == blocker
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder"]  # nothing made


def test_check_writable_names_a_folder_it_may_not_write(tmp_path, monkeypatch):
    # As root every folder is writable; the refusal is what os.access says.
    locked = tmp_path / "locked"
    locked.mkdir()
    monkeypatch.setattr(os, "access", lambda path, how: Path(path) != locked)
    with pytest.raises(SpecError, match=r"cannot create a file here, .*locked is not writable"):
        files.check_writable(locked / "x.json", "--out")
    with pytest.raises(SpecError, match=r"locked: --out: not writable"):
        files.check_writable(locked, "--out", folder=True)


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}  # fmt: skip


def test_replace_folder_replaces_the_whole_folder_and_carries_over_what_it_keeps(tmp_path):
    out = tmp_path / "out"
    with files.replace_folder(out, marker="manifest.json") as staging:
        files.write_text(staging / "manifest.json", "1\n")
        files.write_text(staging / "stale.txt", "from the first run\n")
        files.write_text(staging / "tasks" / "t1.json", "{}\n")
    with files.replace_folder(out, marker="manifest.json", keep=("tasks",)) as staging:
        files.write_text(staging / "manifest.json", "2\n")
        files.write_text(staging / "figures" / "a.png", "png\n")
    assert _tree(out) == {"manifest.json": b"2\n", "figures/a.png": b"png\n",
                          "tasks/t1.json": b"{}\n"}  # fmt: skip
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging or old folder left


@pytest.mark.parametrize("failure", [KeyboardInterrupt, RuntimeError])
def test_a_failing_block_leaves_the_old_folder_as_it_was(tmp_path, failure):
    out = tmp_path / "out"
    with files.replace_folder(out, marker="manifest.json") as staging:
        files.write_text(staging / "manifest.json", "old\n")
        files.write_text(staging / "tasks" / "t1.json", "{}\n")
    before = _tree(out)
    with pytest.raises(failure), files.replace_folder(out, keep=("tasks",)) as staging:
        files.write_text(staging / "manifest.json", "new\n")
        files.write_text(staging / "README.md", "new\n")
        raise failure("stop")
    assert _tree(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_folder_of_the_users_is_never_swept_away(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    refused = pytest.raises(SpecError, match=r"mine: output folder: holds files that are not")
    with refused, files.replace_folder(mine, marker="manifest.json"):
        pytest.fail("the block must not run")
    assert _tree(mine) == {"thesis.tex": b"years of work"}
    assert [p.name for p in tmp_path.iterdir()] == ["mine"]
    # An empty folder, or one holding only the allowed names, is replaced.
    (mine / "thesis.tex").unlink()
    (mine / ".partial").mkdir()
    with files.replace_folder(mine, marker="manifest.json", allowed=(".partial",)) as staging:
        files.write_text(staging / "manifest.json", "{}\n")
    assert _tree(mine) == {"manifest.json": b"{}\n"} and not (mine / ".partial").exists()


def test_the_folder_one_is_in_is_never_replaced(tmp_path, monkeypatch):
    inside = tmp_path / "out" / "deeper"
    inside.mkdir(parents=True)
    monkeypatch.chdir(inside)
    for out in (".", inside, tmp_path / "out"):
        with pytest.raises(SpecError, match="the folder you are in cannot be replaced"):
            files.check_replaceable(out, "--out")
    with files.replace_folder("sub") as staging:  # a folder below it is
        files.write_text(staging / "a.txt", "a\n")
    assert (inside / "sub" / "a.txt").read_text() == "a\n"


# --- Names and paths -----------------------------------------------------------------------

NAME_CHARACTERS = "aZ09_-./\\ ｋé\x00:"


@given(st.text(alphabet=NAME_CHARACTERS, max_size=12))
def test_an_accepted_name_is_one_plain_visible_component_of_the_folder(name):
    try:
        names.check_name(name, "loop name", source="p.toml", key=f"loops.{name}")
    except SpecError as exc:
        assert exc.source == "p.toml" and exc.key == f"loops.{name}"
        assert "invalid loop name" in str(exc)
        return
    folder = Path("/srv/out")
    assert Path(name).parts == (name,) and not name.startswith(".")
    assert names.inside(folder, name).parent == folder
    assert unicodedata.normalize("NFKC", name) == name and name.isascii()
    assert ".." not in name and not name.endswith(".")


@pytest.mark.parametrize(
    ("name", "says"),
    [
        ("../x/y", "not a safe file name"),
        ("/abs/y", "not a safe file name"),
        ("a/b", "not a safe file name"),
        ("a\\b", "not a safe file name"),
        ("..", "not a safe file name"),
        (".hidden", "not a safe file name"),
        ("a.", "not a safe file name"),
        ("", "empty"),
        ("x" * (settings.NAME_MAX_LENGTH + 1), f"{settings.NAME_MAX_LENGTH + 1} characters long"),
        ("ｋ", "Unicode normalisation (NFKC) changes it to 'k'"),
        ("ﬁlter", "changes it to 'filter'"),
    ],
)
def test_check_name_says_why_a_name_is_refused(name, says):
    with pytest.raises(SpecError, match=re.escape(says)) as caught:
        names.check_name(name, "plan name", source="plan.toml", key="name")
    assert str(caught.value).startswith("plan.toml: name: invalid plan name")


@pytest.mark.parametrize("name", ["joint1", "manipulator-limited", "a.b", "con", "x" * 100, "-x"])
def test_check_name_accepts_plain_names(name):
    assert names.check_name(name, "loop name") == name


@pytest.mark.parametrize("parts", [("..", "x"), ("/elsewhere",), ("a", "..", ".."), (".",), ()])
def test_inside_refuses_a_path_that_leaves_its_folder(tmp_path, parts):
    with pytest.raises(SpecError, match="would write outside its output folder"):
        names.inside(tmp_path / "out", *parts)


def test_inside_follows_links_on_the_way_but_not_the_last_one(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out" / "link").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(SpecError, match="outside"):
        names.inside(tmp_path / "out", "link", "a.json")
    # A file written at the link replaces the link (os.replace), not what it points to.
    assert names.inside(tmp_path / "out", "link") == tmp_path / "out" / "link"
    assert names.inside(tmp_path / "out", "sub", "a.json") == tmp_path / "out" / "sub" / "a.json"


# --- Temporaries left by a killed writer -------------------------------------------------------

#: A child process that starts writing ``TARGET`` (a file, or with "folder" a replaced folder) and
#: then, with "kill", is killed by SIGKILL mid-write, or else waits (a live writer) until killed.
WRITER = """
import os, signal, sys, time
from tuner import files
target, kind, fate = sys.argv[1:]
def stop(*args):
    print("writing", flush=True)
    if fate == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(600)
if kind == "file":
    os.replace = stop
    files.write_text(target, "new\\n")
else:
    with files.replace_folder(target) as staging:
        stop()
"""


@contextlib.contextmanager
def writer(target: Path, kind: str, fate: str):
    """A writer process of ``target``, stopped mid-write (see :data:`WRITER`)."""
    child = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(target), kind, fate], cwd=ROOT, stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        assert child.stdout.readline() == "writing\n"
        if fate == "kill":
            child.wait(timeout=60)
        yield child
    finally:
        child.kill()
        child.wait(timeout=60)


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.processes
@pytest.mark.parametrize("kind", ["file", "folder"])
def test_the_next_write_removes_what_a_killed_writer_left_and_keeps_a_live_ones(tmp_path, kind):
    target = tmp_path / ("a.json" if kind == "file" else "out")
    with writer(target, kind, "kill"):
        pass
    orphans = temporaries(tmp_path)
    assert len(orphans) == 1 and orphans[0].startswith(f".{target.name}.")
    unrelated = [tmp_path / f".{target.name}.old.tmp", tmp_path / ".b.json.x-1.abc.tmp"]
    for path in unrelated:  # not a temporary of tuner's (no writer tag), or another target's
        path.write_text("")
    with writer(target, kind, "wait") as live:
        mine = set(temporaries(tmp_path)) - set(orphans) - {p.name for p in unrelated}
        assert len(mine) == 1 and f"-{live.pid}." in mine.pop()
        if kind == "file":
            files.write_text(target, "x\n")
        else:
            with files.replace_folder(target) as staging:
                files.write_text(staging / "b.txt", "b\n")
        left = set(temporaries(tmp_path))
        assert orphans[0] not in left  # the killed writer's, removed
        assert len(left - {p.name for p in unrelated}) == 1  # the live writer's, kept
    assert all(path.exists() for path in unrelated)


@pytest.mark.processes
def test_a_temporary_older_than_the_limit_counts_as_orphaned_whatever_its_process(tmp_path):
    # (Another host's process cannot be asked, and a process id is reused.)
    target = tmp_path / "a.json"
    with writer(target, "file", "wait"):
        (live,) = temporaries(tmp_path)
        old = time.time() - settings.TEMPORARY_MAX_AGE - 60
        os.utime(tmp_path / live, (old, old))
        files.write_text(target, "x\n")
        assert temporaries(tmp_path) == []


def test_a_write_in_progress_in_this_process_is_never_taken_for_an_orphan(tmp_path, monkeypatch):
    target = tmp_path / "a.json"
    replace = os.replace

    def nested(source, destination):  # while the outer write's temporary is there
        monkeypatch.setattr(os, "replace", replace)
        files.write_text(target, "inner\n")
        assert Path(source).exists()
        replace(source, destination)

    monkeypatch.setattr(os, "replace", nested)
    files.write_text(target, "outer\n")
    assert target.read_text() == "outer\n" and temporaries(tmp_path) == []
