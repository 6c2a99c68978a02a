"""Write (or check) the parameter tables of docs/parameters.md from the nodes' specs.

One generated block per node, between the markers of
``tools/parameter_docs.py <node>``; each table is :func:`amscr_ros.params.markdown_table`
of the node module's ``SPECS``, so the page cannot drift from the code.

    .venv/bin/python tools/parameter_docs.py           # rewrite the blocks
    .venv/bin/python tools/parameter_docs.py --check   # exit 1 if one is stale
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PAGE = REPO / "docs" / "parameters.md"
TOOL = "tools/parameter_docs.py"
NODES = ("coil_driver", "rig_sim", "camera", "tracker", "predictor", "recorder", "sweep")


def render(node: str) -> str:
    """The block's text for ``node``: a heading line and the table."""
    from amscr_ros.params import markdown_table

    module = importlib.import_module(f"amscr_ros.nodes.{node}")
    lines = [
        f"`{node}` (`amscr_ros/nodes/{node}.py`, `SPECS`; params file "
        f"`config/nodes/{node}.yaml`):",
        "",
        *markdown_table(module.SPECS),
    ]
    return "\n".join(lines)


def _pattern(node: str) -> re.Pattern[str]:
    from amscr_ros.bench.common import block_markers

    begin, end = block_markers(f"{TOOL} {node}")
    return re.compile(re.escape(begin) + r"\n(.*?)\n" + re.escape(end), re.DOTALL)


def current_blocks(text: str) -> dict[str, str]:
    """The text of each node's block found in ``text``."""
    found = {}
    for node in NODES:
        m = _pattern(node).search(text)
        if m is not None:
            found[node] = m.group(1)
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    parser.add_argument("--page", type=Path, default=PAGE)
    args = parser.parse_args(argv)
    from amscr_ros.bench.common import write_block

    text = args.page.read_text(encoding="utf-8")
    have = current_blocks(text)
    stale = [node for node in NODES if have.get(node) != render(node)]
    if args.check:
        if stale:
            print(
                f"{args.page}: stale parameter table(s) {', '.join(stale)}; run "
                f".venv/bin/python {TOOL}",
                file=sys.stderr,
            )
            return 1
        return 0
    for node in stale:
        write_block(args.page, f"{TOOL} {node}", render(node).splitlines(), title="")
    print(f"{args.page}: {len(stale)} table(s) rewritten ({', '.join(stale) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
