"""
Count the samples a publisher sent that a reader never got, from the publication sequence numbers.

A reliable DDS writer with a KEEP_LAST history removes its oldest sample when the history
is full, acknowledged or not; a reader that was behind (a flood, a full transport) then
never gets it (Fast DDS reports these as ``message_lost`` once a heartbeat tells the
reader).  The reader's own KEEP_LAST history drops its oldest unread sample the same way,
and of that DDS tells the reader nothing.  Every such sample leaves a jump in the sequence
numbers the reader sees: rclpy hands a subscription callback of two parameters the
``message_info`` of each sample (``publication_sequence_number``, and ``publisher_gid`` in
rclpy 9.1 of Kilted, not in rclpy 7.1 of Jazzy), and one writer of rmw_fastrtps_cpp
numbers its samples 1, 2, 3, ... and delivers them in order.

:class:`SequenceGaps` keeps the last number seen per publisher (keyed by its gid) and
counts a jump of n > 1 as n - 1 samples dropped.  Rules:

* The first sample of a publisher is the reader's baseline, never a gap: a late joiner
  of a transient_local writer gets the writer's last ``depth`` samples, so its first
  number is above 1, and what came before was never this reader's to get.  So a drop of
  a publisher's very first samples, before any of its samples arrived, is not counted.
* A number at or below the last one (a duplicate or a reordered sample: DDS delivers
  neither from one writer) is no gap and leaves the last number as it is.
* At most :data:`MAX_PUBLISHERS` publishers are tracked; the one seen least recently is
  forgotten (counted in ``forgotten``), and if it sends again it starts a new baseline.
* Without a publisher gid (Jazzy), or with a number that rmw marks unsupported,
  the samples of different publishers cannot be told apart: none is counted (counted in
  ``unchecked``), so ``dropped`` is then a lower bound.
* The samples after a publisher's last received one are never seen as a gap.

The cost per sample is a few dict operations; memory is bounded by the publisher cap.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Mapping, Optional

MAX_PUBLISHERS = 64
"""Most publishers whose last sequence number is kept."""

SEQUENCE_UNSUPPORTED = 2 ** 64 - 1
"""``RMW_MESSAGE_INFO_SEQUENCE_NUMBER_UNSUPPORTED`` (UINT64_MAX): the rmw does not number."""


def publisher_key(info: Mapping[str, Any]) -> Optional[bytes]:
    """Return the publisher gid of rclpy's ``message_info`` as bytes, or None if it has none."""
    gid = info.get('publisher_gid')
    data = gid.get('data') if isinstance(gid, Mapping) else None
    return bytes(data) if data else None


class SequenceGaps:
    """Samples missing per publisher from the publication sequence numbers (module docstring)."""

    def __init__(self, max_publishers: int = MAX_PUBLISHERS) -> None:
        """Start with no publisher known and every count at zero."""
        self.max_publishers = max_publishers
        self.last: 'OrderedDict[bytes, int]' = OrderedDict()  # least recently seen first
        self.dropped = 0
        """Samples publishers sent that never arrived (sum of the jumps minus one)."""
        self.forgotten = 0
        """Publishers forgotten at the cap (their next sample starts a new baseline)."""
        self.unchecked = 0
        """Samples without a publisher gid or a sequence number: not checked."""
        self.out_of_order = 0
        """Samples numbered at or below their publisher's last one (not gaps)."""

    def take(self, info: Mapping[str, Any]) -> int:
        """Take one sample's ``message_info``; return how many of its publisher's are missing."""
        seq = info.get('publication_sequence_number')
        key = publisher_key(info)
        if key is None or not isinstance(seq, int) or not 0 < seq < SEQUENCE_UNSUPPORTED:
            self.unchecked += 1
            return 0
        last = self.last.get(key)
        if last is None:
            if len(self.last) >= self.max_publishers:
                self.last.popitem(last=False)
                self.forgotten += 1
            self.last[key] = seq
            return 0
        self.last.move_to_end(key)
        if seq <= last:
            self.out_of_order += 1
            return 0
        self.last[key] = seq
        gap = seq - last - 1
        self.dropped += gap
        return gap
