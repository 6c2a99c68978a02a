"""Bags without ROS: rosbag2 MCAP recording, reading, salvage and replay.

The public surface of the bag tools; import from here, not from the modules below
(``from amscr_ros.bags import open_bag, BagWriter, BagError``), as rosbags' ``rosbag2``
package exports its ``Reader``, ``Writer`` and errors. The topic names live in
:mod:`amscr_ros.bags.topics`, which the nodes import on its own (it needs nothing but the
standard library).

Every error raised on purpose derives from :class:`BagError` (itself an
:class:`amscr_ros.errors.AmscrError`); bad arguments are :class:`BagInputError`, also a
``ValueError``.

The names are loaded on first use (PEP 562), so that ``import amscr_ros.bags.topics``
stays free of numpy, rosbags and mcap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from amscr_ros.bags.errors import (
    BagError,
    BagInputError,
    BagReadError,
    BagTypeError,
    BagWriteError,
)
from amscr_ros.lazy import lazy_exports

if TYPE_CHECKING:
    from amscr_ros.bags.reader import Bag, BagMessage, BagRecord, BagTopic, DamageReport, open_bag
    from amscr_ros.bags.replay import (
        Comparison,
        ErrorStats,
        Event,
        Run,
        Snap,
        compare,
        compare_with_robot,
        detect_snaps,
        format_table,
        load_run,
        plot_hysteresis,
        zoh,
    )
    from amscr_ros.bags.salvage import SalvageResult, salvage_bag
    from amscr_ros.bags.topics import DEFAULT_TOPICS, TOPICS, TopicSpec, topic_spec
    from amscr_ros.bags.types import (
        deserialize,
        get_typestore,
        image_pixels,
        make_camera_info,
        make_coil_currents,
        make_diagnostic_array,
        make_experiment_event,
        make_field_request,
        make_field_state,
        make_header,
        make_image,
        make_line_strip_marker,
        make_message,
        make_posture,
        make_time,
        make_tip_measurement,
        msgtype_of,
        new_typestore,
        serialize,
        stamp_ns,
    )
    from amscr_ros.bags.writer import BagWriter, absolute_topic

_MODULES: dict[str, tuple[str, ...]] = {
    "reader": ("Bag", "BagMessage", "BagRecord", "BagTopic", "DamageReport", "open_bag"),
    "salvage": ("SalvageResult", "salvage_bag"),
    "writer": ("BagWriter", "absolute_topic"),
    "replay": (
        "Comparison",
        "ErrorStats",
        "Event",
        "Run",
        "Snap",
        "compare",
        "compare_with_robot",
        "detect_snaps",
        "format_table",
        "load_run",
        "plot_hysteresis",
        "zoh",
    ),
    "topics": ("DEFAULT_TOPICS", "TOPICS", "TopicSpec", "topic_spec"),
    "types": (
        "deserialize",
        "get_typestore",
        "image_pixels",
        "make_camera_info",
        "make_coil_currents",
        "make_diagnostic_array",
        "make_experiment_event",
        "make_field_request",
        "make_field_state",
        "make_header",
        "make_image",
        "make_line_strip_marker",
        "make_message",
        "make_posture",
        "make_time",
        "make_tip_measurement",
        "msgtype_of",
        "new_typestore",
        "serialize",
        "stamp_ns",
    ),
}
_EXPORTS: dict[str, str] = {name: module for module, names in _MODULES.items() for name in names}

__all__ = [
    "DEFAULT_TOPICS",
    "TOPICS",
    "Bag",
    "BagError",
    "BagInputError",
    "BagMessage",
    "BagRecord",
    "BagReadError",
    "BagTopic",
    "BagTypeError",
    "BagWriteError",
    "BagWriter",
    "Comparison",
    "DamageReport",
    "ErrorStats",
    "Event",
    "Run",
    "SalvageResult",
    "Snap",
    "TopicSpec",
    "absolute_topic",
    "compare",
    "compare_with_robot",
    "deserialize",
    "detect_snaps",
    "format_table",
    "get_typestore",
    "image_pixels",
    "load_run",
    "make_camera_info",
    "make_coil_currents",
    "make_diagnostic_array",
    "make_experiment_event",
    "make_field_request",
    "make_field_state",
    "make_header",
    "make_image",
    "make_line_strip_marker",
    "make_message",
    "make_posture",
    "make_time",
    "make_tip_measurement",
    "msgtype_of",
    "new_typestore",
    "open_bag",
    "plot_hysteresis",
    "salvage_bag",
    "serialize",
    "stamp_ns",
    "topic_spec",
    "zoh",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals(), __all__)
