"""Read the leading time stamp of a CDR-serialized message without deserializing it.

A message whose first field is a std_msgs/Header or a builtin_interfaces/Time
(rosgraph_msgs/Clock) starts, after the 4-byte encapsulation header, with
int32 sec and uint32 nanosec in the encapsulation's byte order.
"""

from __future__ import annotations

import struct

_CDR_BE, _CDR_LE = 0x00, 0x01


def leading_stamp_ns(data: bytes | memoryview) -> int | None:
    """Nanoseconds of the leading stamp, or None if `data` is too short or not plain CDR."""
    if len(data) < 12 or data[0] != 0x00 or data[1] not in (_CDR_BE, _CDR_LE):
        return None
    fmt = "<iI" if data[1] == _CDR_LE else ">iI"
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec
