"""The attachment rmw_zenoh puts on every sample, and without which its subscribers drop it.

Three fields in zenoh-ext's serialisation (rmw_zenoh's ``attachment_helpers.cpp``, Jazzy
0.2.4 and later): the publisher's sequence number (int64, from 1), the source time stamp
(int64 nanoseconds since the UNIX epoch) and the publisher's 16-byte GID, written as a
length (one LEB128 byte, 16) and the bytes: 33 bytes, little-endian. The GID is XXH3-128 of
the publisher's liveliness token, low half first, as rmw_zenoh computes it.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import xxhash

SIZE = 33
GID_SIZE = 16
_LAYOUT = struct.Struct("<qqB16s")


class AttachmentError(ValueError):
    """An attachment that is not rmw_zenoh's 33 bytes."""


@dataclass(frozen=True)
class Attachment:
    sequence: int
    stamp_ns: int
    gid: bytes

    def to_bytes(self) -> bytes:
        return _LAYOUT.pack(self.sequence, self.stamp_ns, GID_SIZE, self.gid)

    @classmethod
    def from_bytes(cls, data: bytes) -> Attachment:
        """Read one; anything but the 33-byte layout raises :class:`AttachmentError`."""
        if len(data) != SIZE:
            raise AttachmentError(f"attachment of {len(data)} bytes, not {SIZE}")
        sequence, stamp_ns, length, gid = _LAYOUT.unpack(data)
        if length != GID_SIZE:
            raise AttachmentError(f"GID length {length}, not {GID_SIZE}")
        return cls(sequence, stamp_ns, gid)


def gid_of(token: str) -> bytes:
    """An endpoint's GID from its liveliness token."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")
