"""Salvage a damaged or unfinished bag into a new, valid one.

:func:`salvage_bag` reads everything that is intact in a bag (``open_bag(...,
allow_partial=True)``: damaged chunks skipped and counted, a file without summary
scanned) and writes it, message by message with its log and publish times, into a new
bag folder: complete, with summary, CRCs and ``metadata.yaml``, that every reader opens.
The topics keep their types, their offered QoS and the message definitions the source
embedded; ``custom_data`` is kept and gains ``salvaged_from`` and ``salvage`` (what was
lost). The source is never modified.

This is what to run on the bag of a recorder that was killed, that ran out of disk, or
whose file got damaged: ``amscr salvage BAG --out NEW``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from amscr_ros.bags.errors import BagInputError
from amscr_ros.bags.reader import DamageReport, open_bag
from amscr_ros.bags.writer import BagWriter


@dataclass(frozen=True)
class SalvageResult:
    """What :func:`salvage_bag` did.

    Attributes
    ----------
    source, target : Path
    messages : int
        Messages written to the new bag.
    per_topic : dict of str to int
        The same, per topic.
    damage : DamageReport
        What could not be read from the source.
    source_partial : bool
        The source was damaged or unfinished (False: it was intact, the target is a copy).
    warning : str
        The source's warning (what was read, what was lost).
    """

    source: Path
    target: Path
    messages: int
    per_topic: dict[str, int]
    damage: DamageReport
    source_partial: bool
    warning: str

    @property
    def messages_lost(self) -> int:
        """Messages known to be lost (see :class:`DamageReport`)."""
        return self.damage.messages_lost

    def describe(self) -> str:
        """One line for humans."""
        if not self.source_partial:
            return (
                f"{self.source} was intact: copied its {self.messages} messages to {self.target}"
            )
        lost = self.damage.describe() or "nothing lost that the file records"
        return f"salvaged {self.messages} messages from {self.source} into {self.target} ({lost})"

    def as_dict(self) -> dict[str, Any]:
        return {
            "source": str(self.source),
            "target": str(self.target),
            "messages": self.messages,
            "per_topic": dict(self.per_topic),
            "messages_lost": self.damage.messages_lost,
            "unknown_regions": self.damage.unknown_regions,
            "damaged_regions": [
                {
                    "file": name,
                    "offset": region.offset,
                    "length": region.length,
                    "reason": region.reason,
                    "messages_lost": region.messages_lost,
                }
                for name, region in self.damage.regions
            ],
            "source_partial": self.source_partial,
            "warning": self.warning,
        }


def salvage_bag(
    source: Path | str, target: Path | str, *, compression: str | None = None
) -> SalvageResult:
    """Copy what is intact of ``source`` into a new complete bag ``target``.

    Parameters
    ----------
    source : path
        Bag folder or ``.mcap`` file, damaged, unfinished or intact.
    target : path
        New bag folder; must not exist.
    compression : {None, "zstd"}
        Chunk compression of the new bag.

    Raises
    ------
    BagReadError
        Nothing of ``source`` can be read (missing, not an MCAP file).
    BagWriteError
        ``target`` exists or cannot be written.
    BagInputError
        ``target`` is ``source`` or inside it.
    """
    src, dst = Path(source), Path(target)
    if dst.resolve() == src.resolve() or src.resolve() in dst.resolve().parents:
        raise BagInputError(f"the salvaged bag {dst} must not be the source {src} or inside it")
    bag = open_bag(src, allow_partial=True)
    custom = dict(bag.custom_data)
    custom["salvaged_from"] = str(src)
    custom["salvage"] = bag.damage.describe() or (
        "source unfinished, nothing lost that the file records" if bag.partial else "intact"
    )
    topics = [
        (info.name, info.msgtype, [dict(p) for p in info.offered_qos_profiles] or "reliable")
        for info in bag.topics.values()
    ]
    with BagWriter(
        dst, topics=topics, compression=compression, custom_data=custom, typestore=bag.typestore
    ) as out:
        for record in bag.records():
            out.write_serialized(
                record.topic, record.t_ns, record.data, publish_ns=record.publish_ns
            )
        per_topic = out.stats()
    return SalvageResult(
        src, dst, sum(per_topic.values()), per_topic, bag.damage, bag.partial, bag.warning
    )
