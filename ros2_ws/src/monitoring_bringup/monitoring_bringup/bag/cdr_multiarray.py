"""Read a std_msgs Int32MultiArray / Float64MultiArray straight from its CDR bytes.

The recorder files assignments, visits, live trackers and MPC statistics under the tick in their
data (bag.log_time); deserialising each into a Python message cost ~45 us, this ~5 us.  Layout
(plain CDR, alignment relative to the byte after the 4-byte encapsulation header): uint32 number of
dimensions, per dimension a string label (uint32 length with the NUL, bytes) and uint32 size and
stride; uint32 data_offset; uint32 number of values, then the values (int32, or float64 aligned
to 8).  Anything unexpected returns None (the caller then deserialises the usual way).
"""

from __future__ import annotations

import struct

_ENCAPSULATION = 4
_CDR_BE, _CDR_LE = 0x00, 0x01


def multiarray(data: bytes | memoryview, float64: bool) -> tuple[list[str], tuple] | None:
    """(dimension labels, values) of a serialised Int32MultiArray (float64=False) or Float64MultiArray."""
    buf = bytes(data)
    if len(buf) < _ENCAPSULATION + 12 or buf[0] != 0x00 or buf[1] not in (_CDR_BE, _CDR_LE):
        return None
    end = "<" if buf[1] == _CDR_LE else ">"
    u32 = struct.Struct(end + "I")
    pos = _ENCAPSULATION
    try:
        (count,) = u32.unpack_from(buf, pos)
        pos += 4
        if count > len(buf):
            return None
        labels = []
        for _ in range(count):
            (length,) = u32.unpack_from(buf, pos)
            pos += 4
            if length < 1 or pos + length > len(buf) or buf[pos + length - 1] != 0:
                return None
            labels.append(buf[pos:pos + length - 1].decode("utf-8"))
            pos += length
            pos += -(pos - _ENCAPSULATION) % 4
            pos += 8  # size, stride
        pos += 4  # data_offset
        (values,) = u32.unpack_from(buf, pos)
        pos += 4
        if float64:
            pos += -(pos - _ENCAPSULATION) % 8
            size = 8 * values
        else:
            size = 4 * values
        if pos + size > len(buf):
            return None
        return labels, struct.unpack_from(f"{end}{values}{'d' if float64 else 'i'}", buf, pos)
    except (struct.error, UnicodeDecodeError):
        return None
