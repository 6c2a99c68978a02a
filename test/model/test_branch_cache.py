"""The branch-table cache: where it lives, rebuilt on any read failure, written atomically."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.model import Robot, branches
from amscr_ros.model.branches import BranchTable, cached_table, table_path

REPO = Path(__file__).resolve().parents[2]
STEP_RAD = float(np.radians(2.0))  # a coarse grid: a table in a fraction of a second


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


@pytest.fixture(scope="module")
def reference(robot: Robot, tmp_path_factory: pytest.TempPathFactory) -> BranchTable:
    folder = tmp_path_factory.mktemp("reference_cache")
    return cached_table(robot, step_rad=STEP_RAD, directory=folder).table


def assert_same(a: BranchTable, b: BranchTable) -> None:
    assert a.key == b.key
    np.testing.assert_array_equal(a.phi_rad, b.phi_rad)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.slope, b.slope)


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.is_file() and p.suffix != ".npz")


# -- where ---------------------------------------------------------------------------
def test_cache_dir_env_then_xdg_then_home(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("AMSCR_CACHE_DIR", str(tmp_path / "chosen"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert branches.cache_dir() == tmp_path / "chosen"
    monkeypatch.delenv("AMSCR_CACHE_DIR")
    assert branches.cache_dir() == tmp_path / "xdg" / "amscr_ros"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # the XDG spec: ignore it
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert branches.cache_dir() == tmp_path / "home" / ".cache" / "amscr_ros"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert branches.cache_dir() == tmp_path / "home" / ".cache" / "amscr_ros"


def test_the_default_cache_is_outside_the_source_tree(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("AMSCR_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    folder = branches.cache_dir().resolve()
    assert REPO not in folder.parents and folder != REPO
    package = Path(branches.__file__).resolve().parents[1]
    assert package not in folder.parents


def test_the_tests_use_a_session_folder(session_cache_dir: Path) -> None:
    assert branches.cache_dir() == session_cache_dir
    assert REPO not in session_cache_dir.resolve().parents


# -- read failures --------------------------------------------------------------------
def test_built_then_loaded(robot: Robot, reference: BranchTable, tmp_path: Path) -> None:
    first = cached_table(robot, step_rad=STEP_RAD, directory=tmp_path)
    assert (first.source, first.saved) == ("built", True)
    assert first.path == table_path(robot, step_rad=STEP_RAD, directory=tmp_path)
    again = cached_table(robot, step_rad=STEP_RAD, directory=tmp_path)
    assert again.source == "loaded" and "loaded from the cache" in again.describe()
    assert_same(again.table, reference)
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize(
    "damage",
    ["truncated", "empty", "garbage", "another_key", "bad_shapes", "directory"],
)
def test_a_damaged_cache_file_is_rebuilt(
    robot: Robot, reference: BranchTable, tmp_path: Path, damage: str
) -> None:
    path = cached_table(robot, step_rad=STEP_RAD, directory=tmp_path).path
    data = path.read_bytes()
    if damage == "truncated":  # np.load raised EOFError / BadZipFile here before
        path.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "garbage":
        path.write_bytes(b"PK\x03\x04" + os.urandom(200))
    elif damage == "another_key":
        np.savez(path, version=branches.TABLE_VERSION, key=np.array("not this one"))
    elif damage == "bad_shapes":
        np.savez(
            path,
            phi_rad=np.zeros(3),
            theta=np.zeros((2, 2)),
            slope=np.zeros((2, 2)),
            folds=np.zeros(2),
            lam=1.0,
            key=np.array(reference.key),
            version=branches.TABLE_VERSION,
        )
    else:  # a folder where the file should be: cannot be read, cannot be replaced
        path.unlink()
        path.mkdir()
    got = cached_table(robot, step_rad=STEP_RAD, directory=tmp_path)
    assert got.source == "rebuilt"
    assert_same(got.table, reference)
    if damage == "directory":
        assert not got.saved and "not cached" in got.describe()
    else:
        assert got.saved
        assert cached_table(robot, step_rad=STEP_RAD, directory=tmp_path).source == "loaded"
    assert leftovers(tmp_path) == []


def test_an_unwritable_cache_keeps_the_table_in_memory(
    robot: Robot, reference: BranchTable, tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    got = cached_table(robot, step_rad=STEP_RAD, directory=blocker)
    assert got.source == "built" and not got.saved and got.note
    assert_same(got.table, reference)


# -- concurrent writers -----------------------------------------------------------------
def test_concurrent_saves_leave_one_valid_file(reference: BranchTable, tmp_path: Path) -> None:
    path = tmp_path / "branch_tables" / f"{reference.key}.npz"
    writers = 8
    barrier = threading.Barrier(writers)
    errors: list[BaseException] = []

    def write() -> None:
        try:
            barrier.wait()
            for _ in range(5):
                reference.save(path)
        except BaseException as err:  # noqa: BLE001 - reported below
            errors.append(err)

    threads = [threading.Thread(target=write) for _ in range(writers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    loaded = BranchTable.load(path, reference.key)
    assert loaded is not None
    assert_same(loaded, reference)
    assert leftovers(tmp_path) == []


def test_two_builder_processes_leave_one_valid_file(
    robot: Robot, reference: BranchTable, tmp_path: Path
) -> None:
    code = (
        "import sys, numpy as np\n"
        "from pathlib import Path\n"
        "from amscr_ros.model import Robot\n"
        "from amscr_ros.model.branches import cached_table\n"
        f"got = cached_table(Robot(), step_rad={STEP_RAD!r}, directory=Path(sys.argv[1]))\n"
        "print(got.source, got.saved)\n"
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(tmp_path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=240)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert all(out.split()[-1] == "True" for out in outs), outs
    got = cached_table(robot, step_rad=STEP_RAD, directory=tmp_path)
    assert got.source == "loaded"
    assert_same(got.table, reference)
    assert leftovers(tmp_path) == []
