"""Root pytest configuration: a private, loopback-only ROS 2 graph for each test session.

Set at import time, before any test module can import rclpy (DDS reads these when the
first context is created):

- ``ROS_DOMAIN_ID``: the one rule of :func:`amscr_ros.bringup.domain_id` for a test
  session: ``AMSCR_TEST_ROS_DOMAIN_ID`` if set, else derived from the pid (1..101, the
  range Fast DDS's default port mapping keeps clear of Linux's ephemeral ports) and never
  the shell's own ``ROS_DOMAIN_ID``, so two sessions on one machine (two developers, CI)
  and a rig running in the shell do not see each other's nodes. Everything the tests
  start (``amscr rig``, node processes) then runs in this domain.
- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: discovery never leaves the machine.
- ``ROS_LOG_DIR``: node log files go to ``log/ros`` in the repo (unless set).

And for the whole session (fixture :func:`session_cache_dir`): ``AMSCR_CACHE_DIR`` is a
fresh temporary folder, so the branch tables the tests build never land in the user's
cache or the source tree, and every session starts from an empty cache.

Markers (registered in pytest.ini): ``slow`` (deselected by default) and ``ros`` (needs
rclpy; skipped, with the reason, where rclpy is not installed).
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from amscr_ros.bringup.domain import domain_id

REPO = Path(__file__).resolve().parent.parent


def session_domain_id(pid: int | None = None) -> int:
    """The ROS domain of this test session (:func:`amscr_ros.bringup.domain_id`, purpose "test").

    ``$AMSCR_TEST_ROS_DOMAIN_ID`` if set, else ``1 + pid % 101`` moved off the shell's
    ``ROS_DOMAIN_ID``.
    """
    return domain_id("test", pid=pid)


os.environ["ROS_DOMAIN_ID"] = str(session_domain_id())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_LOG_DIR", str(REPO / "log" / "ros"))

HAVE_RCLPY = importlib.util.find_spec("rclpy") is not None
CACHE_ENV = "AMSCR_CACHE_DIR"  # amscr_ros.model.branches.CACHE_ENV


@pytest.fixture(scope="session", autouse=True)
def session_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A per-session cache folder in ``$AMSCR_CACHE_DIR`` (node processes inherit it)."""
    folder = tmp_path_factory.mktemp("amscr_cache")
    saved = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(folder)
    try:
        yield folder
    finally:
        if saved is None:
            os.environ.pop(CACHE_ENV, None)
        else:
            os.environ[CACHE_ENV] = saved


def pytest_report_header(config: pytest.Config) -> str:
    return (
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']} "
        f"rclpy={'yes' if HAVE_RCLPY else 'not installed'}"
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if HAVE_RCLPY:
        return
    skip = pytest.mark.skip(reason="needs rclpy (run `make test`, which sets up .venv)")
    for item in items:
        if item.get_closest_marker("ros") is not None:
            item.add_marker(skip)
