"""The ROS environment of the processes the bring-up starts: one rule for the domain id.

DDS discovery stays on the loopback interface (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
for every process started from here, and the domain id follows :func:`domain_id`:

1. the purpose's own variable, if the purpose has one and it is set
   (``AMSCR_TEST_ROS_DOMAIN_ID`` for a test session, ``AMSCR_BENCH_ROS_DOMAIN_ID`` for the
   benchmarks);
2. for a *shared* purpose (``rig``: ``amscr rig``, ``amscr demo``), the shell's
   ``ROS_DOMAIN_ID``, so that ``ros2 topic echo`` in the same shell sees the rig;
3. otherwise ``1 + pid % 101``; a *private* purpose (tests, benchmarks) moves off the
   shell's ``ROS_DOMAIN_ID`` when the two coincide, so that a rig running in the shell
   neither disturbs nor sees it.

Ids are 0..101: the range Fast DDS's default port mapping keeps clear of Linux's
ephemeral ports (participant ports 7400 + 250 * id + ...).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from amscr_ros.bringup.errors import BringupInputError

MAX_DOMAIN_ID = 101


@dataclass(frozen=True)
class DomainPurpose:
    """Who asks for a domain id: its own variable (or None) and whether it is private."""

    variable: str | None
    private: bool


PURPOSES: Mapping[str, DomainPurpose] = MappingProxyType(
    {
        "rig": DomainPurpose(None, private=False),
        "test": DomainPurpose("AMSCR_TEST_ROS_DOMAIN_ID", private=True),
        "bench": DomainPurpose("AMSCR_BENCH_ROS_DOMAIN_ID", private=True),
    }
)
"""The purposes of :func:`domain_id`."""


def _parse(value: str, source: str) -> int:
    try:
        number = int(value.strip())
    except ValueError:
        number = -1
    if not 0 <= number <= MAX_DOMAIN_ID:
        raise BringupInputError(
            f"{source}={value!r} is not a ROS domain id: an integer in 0..{MAX_DOMAIN_ID}"
        )
    return number


def domain_id(
    purpose: str = "rig",
    *,
    environ: Mapping[str, str] | None = None,
    pid: int | None = None,
) -> int:
    """The ROS domain id for ``purpose`` (``rig``, ``test`` or ``bench``): the rule above.

    Raises
    ------
    BringupInputError
        Unknown purpose, or a variable that is not an integer in 0..101.
    """
    try:
        how = PURPOSES[purpose]
    except KeyError:
        raise BringupInputError(
            f"unknown domain purpose {purpose!r}; known: {', '.join(PURPOSES)}"
        ) from None
    env = os.environ if environ is None else environ
    if how.variable and env.get(how.variable, "").strip():
        return _parse(env[how.variable], how.variable)
    shell = env.get("ROS_DOMAIN_ID", "").strip()
    if shell and not how.private:
        return _parse(shell, "ROS_DOMAIN_ID")
    chosen = 1 + (os.getpid() if pid is None else pid) % MAX_DOMAIN_ID
    if how.private and shell == str(chosen):
        chosen = 1 + chosen % MAX_DOMAIN_ID
    return chosen


def ros_environment(
    *,
    domain: int,
    log_dir: Path | None = None,
    base: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """The environment of a node process: ``base`` (default ``os.environ``) with the ROS settings.

    ``ROS_DOMAIN_ID`` = ``domain``; ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (always:
    DDS never leaves the machine); ``ROS_LOG_DIR`` = ``log_dir`` when given (else the
    base's, if any); unbuffered, uncoloured output so that logs arrive line by line.
    """
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(_parse(str(domain), "domain"))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if log_dir is not None:
        env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


__all__ = ["MAX_DOMAIN_ID", "PURPOSES", "DomainPurpose", "domain_id", "ros_environment"]
