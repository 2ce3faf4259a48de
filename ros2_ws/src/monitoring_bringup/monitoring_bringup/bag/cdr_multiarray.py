"""Read a std_msgs Int32MultiArray / Float64MultiArray straight from its CDR bytes (the recorder's tick).

The recorder files assignments, visits, live trackers and MPC statistics under the tick in their
data (bag.log_time); deserialising each into a Python message cost ~45 us.  The CDR layout and its
checks are `monitoring_common.codec.cdr`'s; anything unexpected returns None here (the caller then
deserialises the usual way).
"""

from __future__ import annotations

from ellipsoid_map.errors import MessageError
from monitoring_common.codec import cdr


def multiarray(data: bytes | memoryview, float64: bool) -> tuple[list[str], tuple] | None:
    """(dimension labels, values) of a serialised Int32MultiArray (float64=False) or Float64MultiArray."""
    decode = cdr.decode_float64_multiarray if float64 else cdr.decode_int32_multiarray
    try:
        dims, _offset, values = decode(bytes(data))
    except MessageError:
        return None
    return [d[0] for d in dims], tuple(values.tolist())
