"""The README's physics figures are generated (tools/readme_figures.py): they must be current.

A change to the engine that moves a quoted number fails here until the README is
regenerated with ``.venv/bin/python tools/readme_figures.py``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def tool() -> ModuleType:
    path = REPO / "tools" / "readme_figures.py"
    spec = importlib.util.spec_from_file_location("readme_figures", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fresh(tool: ModuleType) -> dict[str, str]:
    """Every block computed once from the commands (about 6 s of CPU)."""
    rendered: dict[str, str] = tool.render()
    return rendered


def test_readme_figures_match_the_commands_that_make_them(
    tool: ModuleType, fresh: dict[str, str]
) -> None:
    have = tool.current_blocks((REPO / "README.md").read_text(encoding="utf-8"))
    assert set(have) == set(tool.BLOCKS), "README.md lost a generated block"
    stale = [name for name in tool.BLOCKS if fresh[name] != have[name]]
    assert not stale, (
        f"README figures in block(s) {stale} are stale: run .venv/bin/python "
        "tools/readme_figures.py"
    )


def test_every_block_names_its_command(fresh: dict[str, str]) -> None:
    for name, text in fresh.items():
        assert "`amscr " in text or "model/" in text, name


def test_the_check_fails_on_a_drifted_figure(tool: ModuleType, tmp_path: Path) -> None:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = tool.current_blocks(text)["convexity"]
    drifted = tmp_path / "README.md"
    drifted.write_text(text.replace(block, block.replace("9.79", "9.80")), encoding="utf-8")
    only = ["--only", "convexity", "--readme", str(drifted)]
    assert tool.main(["--check", *only]) == 1
    assert tool.main(only) == 0  # regenerates it
    assert tool.main(["--check", *only]) == 0


def test_the_shipped_replay_table_is_what_replay_prints_now(tmp_path: Path) -> None:
    """docs/replay/replay_table.txt (quoted by the README) is ``amscr replay``'s own output.

    Regenerate with ``.venv/bin/amscr replay bags/reference_short_sweep_conventional
    --out docs/replay`` when the replay changes.
    """
    import contextlib
    import io

    from amscr_ros.cli import main

    with contextlib.redirect_stdout(io.StringIO()):
        status = main(
            [
                "replay",
                str(REPO / "bags" / "reference_short_sweep_conventional"),
                "--out",
                str(tmp_path),
            ]
        )
    assert status == 0
    now = (tmp_path / "replay_table.txt").read_text(encoding="utf-8")
    shipped = (REPO / "docs" / "replay" / "replay_table.txt").read_text(encoding="utf-8")
    assert shipped == now, "docs/replay/replay_table.txt is stale: regenerate it (docstring)"
