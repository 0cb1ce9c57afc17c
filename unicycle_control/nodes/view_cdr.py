"""nav_msgs/Path as serialized CDR, written from numpy arrays.

A Path of a few hundred poses costs about 1 ms to convert and publish as a
Python message here (every pose a PoseStamped object), against a few
microseconds as bytes (``Publisher.publish`` takes serialized messages as
they are). The view publishes its trails every step, so it writes the bytes
itself: the layout is plain XCDR1 little endian, as rmw_fastrtps writes it
(a 4-byte encapsulation header, then each field aligned to its size counted
from after the header); a test holds the bytes equal to rclpy's
serialization.
"""
from __future__ import annotations

import struct

import numpy as np

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) // n * n


def _string(out: bytearray, text: bytes) -> None:
    out += b"\0" * (_align(len(out), 4) - len(out))
    out += struct.pack("<I", len(text) + 1) + text + b"\0"


class PathEncoder:
    """Serializes nav_msgs/Path messages whose poses are all in ``frame_id``
    and planar (z = 0, orientation a yaw): ``encode(stamp, poses, stamps)``."""

    def __init__(self, frame_id: str) -> None:
        self.frame = frame_id.encode()
        n = len(self.frame) + 1
        doubles = _align(12 + n, 8)
        #: one PoseStamped starting at an offset that is a multiple of 8 (every one after the first)
        self._dtype = np.dtype({"names": ["sec", "nsec", "len", "frame", "pose"],
                                "formats": ["<i4", "<u4", "<u4", f"S{n}", ("<f8", 7)],
                                "offsets": [0, 4, 8, 12, doubles], "itemsize": doubles + 56})

    def encode(self, stamp: int, poses: np.ndarray, stamps: np.ndarray | None = None) -> bytes:
        """The CDR of a Path stamped ``stamp`` [ns] with ``poses`` (N, 3) x,
        y, heading, each stamped ``stamps`` [ns] (default: ``stamp``)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        count = len(poses)
        stamps = np.full(count, stamp, dtype=np.int64) if stamps is None else np.asarray(stamps, dtype=np.int64)
        out = bytearray()
        out += struct.pack("<iI", *divmod(stamp, 1_000_000_000))
        _string(out, self.frame)
        out += b"\0" * (_align(len(out), 4) - len(out))
        out += struct.pack("<I", count)
        if not count:
            return _ENCAPSULATION + bytes(out)
        half = 0.5 * poses[:, 2]
        values = np.zeros((count, 7))
        values[:, 0], values[:, 1] = poses[:, 0], poses[:, 1]
        values[:, 5], values[:, 6] = np.sin(half), np.cos(half)
        sec, nsec = np.divmod(stamps, 1_000_000_000)
        # The first pose: wherever the header left it (a multiple of 4).
        out += struct.pack("<iI", int(sec[0]), int(nsec[0]))
        _string(out, self.frame)
        out += b"\0" * (_align(len(out), 8) - len(out))
        out += values[0].astype("<f8").tobytes()
        if count > 1:  # the rest: each starts at a multiple of 8, one record layout
            rest = np.zeros(count - 1, dtype=self._dtype)
            rest["sec"], rest["nsec"] = sec[1:], nsec[1:]
            rest["len"] = len(self.frame) + 1
            rest["frame"] = self.frame
            rest["pose"] = values[1:]
            out += rest.tobytes()
        return _ENCAPSULATION + bytes(out)
