"""The view's messages as serialized CDR, written from arrays and templates.

A Path of a few hundred poses costs about 1 ms to convert and publish as a
Python message here (every pose a PoseStamped object), against a few
microseconds as bytes (``Publisher.publish`` takes serialized messages as
they are); a MarkerArray of four markers about 0.2 ms. The view sends them
every step, so it writes the bytes itself:

* :class:`PathEncoder`: a nav_msgs/Path from records (one PoseStamped each,
  numpy): a trail's records are made from its arrays when it is sent, the
  stretch ahead is a slice of the path's records, made once per path;
* :class:`Template`: any message serialized once by rclpy, then only the
  numbers that change (stamps, poses) written into a copy of its bytes at
  the offsets found for them.

The nodes of the lockstep chain write their messages of every step from
templates too (:class:`OdometryEncoder`, :class:`TwistStampedEncoder`,
:class:`ReferenceEncoder`: the bytes of the messages nodes/conversions.py
builds).

It reads its inputs from their bytes too (:func:`odom_from_cdr`,
:func:`reference_from_cdr`), checked by the same rules as every node's
(nodes/conversions.py), and so do the lockstep nodes of the step chain
(:func:`odom_input_from_cdr`, :func:`twist_stamped_from_cdr`): a Python
message made from a delivery costs ten times or more what reading the
numbers from its bytes does, and a lockstep step takes five deliveries
(docs/architecture.md has the figures).

The layout is plain XCDR1 little endian, as rmw_fastrtps writes it (a 4-byte
encapsulation header, then each field aligned to its size counted from
after the header); tests hold the bytes to rclpy's deserialization.
"""
from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.geometry import seconds_to_ns, yaw_to_quaternion
from ..core.trajectory import RefSample
from .conversions import (InvalidMessage, OdomState, odom_from_msg, odom_state, odom_to_msg, reference_from_msg,
                          reference_sample, reference_to_msg, stamp_ns, twist_stamped)

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) // n * n


class PathEncoder:
    """nav_msgs/Path messages whose poses are all in ``frame_id`` and planar
    (z = 0, orientation a yaw)."""

    def __init__(self, frame_id: str) -> None:
        self.frame = frame_id.encode()
        n = len(self.frame) + 1
        doubles = _align(12 + n, 8)
        #: one PoseStamped starting at an offset that is a multiple of 8 (every one after the first)
        self.dtype = np.dtype({"names": ["sec", "nsec", "len", "frame", "pose"],
                               "formats": ["<i4", "<u4", "<u4", f"S{n}", ("<f8", 7)],
                               "offsets": [0, 4, 8, 12, doubles], "itemsize": doubles + 56})
        head = bytearray(8)
        head += struct.pack("<I", n) + self.frame + b"\0"
        head += b"\0" * (_align(len(head), 4) - len(head))
        self._head = bytes(head)  # header stamp (patched), frame_id, up to the pose count
        first = len(head) + 4
        self._first_aligned = first % 8 == 0
        self._first_doubles = _align(first + 12 + n, 8) - first  # record 0's pose offset when it is not aligned

    def records(self, poses: np.ndarray, stamps: np.ndarray | int) -> np.ndarray:
        """The records of ``poses`` (N, 3: x, y, heading) stamped ``stamps`` [ns] (one or N)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        out = np.zeros(len(poses), dtype=self.dtype)
        sec, nsec = np.divmod(np.broadcast_to(np.asarray(stamps, dtype=np.int64), (len(poses),)), 1_000_000_000)
        out["sec"], out["nsec"], out["len"], out["frame"] = sec, nsec, len(self.frame) + 1, self.frame
        half = 0.5 * poses[:, 2]
        pose = out["pose"]
        pose[:, 0], pose[:, 1], pose[:, 5], pose[:, 6] = poses[:, 0], poses[:, 1], np.sin(half), np.cos(half)
        return out

    def message(self, stamp: int, records: np.ndarray) -> bytes:
        """The CDR of a Path stamped ``stamp`` [ns] holding ``records`` (of :meth:`records`)."""
        head = bytearray(self._head)
        struct.pack_into("<iI", head, 0, *divmod(stamp, 1_000_000_000))
        parts = [_ENCAPSULATION, head, struct.pack("<I", len(records))]
        if len(records) and not self._first_aligned:  # record 0 padded to the offset it lands on
            r = records[0]
            n = len(self.frame) + 1
            first = bytearray(struct.pack("<iII", int(r["sec"]), int(r["nsec"]), n) + self.frame + b"\0")
            first += b"\0" * (self._first_doubles - len(first))
            parts += [bytes(first), r["pose"].astype("<f8").tobytes()]
            records = records[1:]
        parts.append(records.tobytes())
        return b"".join(parts)

    def encode(self, stamp: int, poses: np.ndarray, stamps: np.ndarray | None = None) -> bytes:
        """The CDR of a Path stamped ``stamp`` with ``poses`` (N, 3), each stamped ``stamps`` (default ``stamp``)."""
        return self.message(stamp, self.records(poses, stamp if stamps is None else stamps))


class Template:
    """A message serialized once, whose numbers (``fields``: attribute paths
    such as ``"markers[2].pose.position.x"``) are written into a copy of its
    bytes for each message: :meth:`bytes` with one value per field, in order.
    Each field's offset is found by serializing the message with a distinct
    marker value in it; integer fields (``sec``, ``nanosec``) are 4 bytes,
    the rest 8-byte doubles."""

    def __init__(self, msg: Any, fields: list[str]) -> None:
        from rclpy.serialization import serialize_message

        self.fields = list(fields)
        kinds = ["<i" if f.endswith(".sec") else "<I" if f.endswith(".nanosec") else "<d" for f in fields]
        for i, field in enumerate(fields):  # distinct markers, so that each field's offset is unique
            _set(msg, field, 1_000_003 + 7919 * i if kinds[i] != "<d" else math.pi * 1e6 + i)
        data = serialize_message(msg)
        self.offsets = []
        for i, (field, kind) in enumerate(zip(fields, kinds)):
            marker = struct.pack(kind, 1_000_003 + 7919 * i if kind != "<d" else math.pi * 1e6 + i)
            at = data.find(marker)
            if at < 0 or data.find(marker, at + 1) >= 0:
                raise ValueError(f"cannot locate {field} in the serialized message")
            self.offsets.append(at)
        self._data = bytearray(data)
        # Fields given one after the other that lie one after the other in the
        # bytes (a stamp's sec and nanosec, a position's x and y) are written by
        # one Struct: (Struct, offset, first value, after the last value).
        self._plan: list[tuple[struct.Struct, int, int, int]] = []
        for i, (offset, kind) in enumerate(zip(self.offsets, kinds)):
            if self._plan:
                packer, at, first, _ = self._plan[-1]
                if at + packer.size == offset:
                    self._plan[-1] = (struct.Struct(packer.format + kind[1]), at, first, i + 1)
                    continue
            self._plan.append((struct.Struct(kind), offset, i, i + 1))

    def bytes(self, *values) -> bytes:
        data = self._data
        for packer, offset, first, end in self._plan:
            packer.pack_into(data, offset, *values[first:end])
        return bytes(data)


def _set(msg: Any, path: str, value: Any) -> None:
    *parents, leaf = path.split(".")
    for part in parents:
        name, _, index = part.partition("[")
        msg = getattr(msg, name)
        if index:
            msg = msg[int(index.rstrip("]"))]
    name, _, index = leaf.partition("[")
    if index:  # an element of an array field, e.g. data[2]
        getattr(msg, name)[int(index.rstrip("]"))] = value
    else:
        setattr(msg, leaf, value)


# -- writing the lockstep chain's messages ----------------------------------------------
# Filling a Python message and publishing it costs its conversion and
# serialization, several times what writing the same bytes from a template
# does. The encoders give exactly the bytes of the message the conversions build.
class _Encoder:
    """One message type as CDR bytes from its numbers: a :class:`Template`
    of ``FIELDS`` over the message :meth:`_make` builds from its strings
    (the frame ids), one per set of strings (a node has one or two)."""

    FIELDS: tuple[str, ...] = ()
    KEEP = 8  # templates kept; more sets of strings than that start afresh

    def __init__(self) -> None:
        self._templates: dict[tuple[str, ...], Template] = {}

    def _make(self, *strings: str) -> Any:
        raise NotImplementedError

    def _bytes(self, strings: tuple[str, ...], *values) -> bytes:
        template = self._templates.get(strings)
        if template is None:
            if len(self._templates) >= self.KEEP:
                self._templates.clear()
            template = self._templates[strings] = Template(self._make(*strings), list(self.FIELDS))
        return template.bytes(*values)


class OdometryEncoder(_Encoder):
    """The bytes of conversions.odom_to_msg's nav_msgs/Odometry."""

    FIELDS = ("header.stamp.sec", "header.stamp.nanosec", "pose.pose.position.x", "pose.pose.position.y",
              "pose.pose.orientation.z", "pose.pose.orientation.w", "twist.twist.linear.x", "twist.twist.angular.z")

    def _make(self, frame_id: str, child_frame_id: str) -> Any:
        return odom_to_msg(0, frame_id, child_frame_id, 0.0, 0.0, 0.0, 0.0, 0.0)

    def encode(self, stamp: int, frame_id: str, child_frame_id: str, xb: float, yb: float, psi: float, u: float,
               w: float) -> bytes:
        _, _, qz, qw = yaw_to_quaternion(psi)  # x and y are 0, as in the template
        return self._bytes((frame_id, child_frame_id), *divmod(stamp, 1_000_000_000), xb, yb, qz, qw, u, w)


class TwistStampedEncoder(_Encoder):
    """The bytes of conversions.twist_stamped's geometry_msgs/TwistStamped."""

    FIELDS = ("header.stamp.sec", "header.stamp.nanosec", "twist.linear.x", "twist.angular.z")

    def _make(self, frame_id: str) -> Any:
        return twist_stamped(0, frame_id, 0.0, 0.0)

    def encode(self, stamp: int, frame_id: str, u: float, w: float) -> bytes:
        return self._bytes((frame_id,), *divmod(stamp, 1_000_000_000), u, w)


class ReferenceEncoder(_Encoder):
    """The bytes of conversions.reference_to_msg's trajectory_msgs/MultiDOFJointTrajectory."""

    FIELDS = ("header.stamp.sec", "header.stamp.nanosec", "points[0].transforms[0].translation.x",
              "points[0].transforms[0].translation.y", "points[0].velocities[0].linear.x",
              "points[0].velocities[0].linear.y", "points[0].accelerations[0].linear.x",
              "points[0].accelerations[0].linear.y", "points[0].time_from_start.sec",
              "points[0].time_from_start.nanosec")

    def _make(self, frame_id: str) -> Any:
        return reference_to_msg(0, frame_id, 0.0, RefSample(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))

    def encode(self, stamp: int, frame_id: str, tau: float, ref: RefSample) -> bytes:
        tau_ns = max(0, seconds_to_ns(tau))
        return self._bytes((frame_id,), *divmod(stamp, 1_000_000_000), *ref,
                           *divmod(tau_ns, 1_000_000_000))


# -- reading the inputs ---------------------------------------------------------------
# Deserializing an Odometry into a Python message costs about 0.15 ms here;
# the view reads four numbers of it, so it reads them from the bytes. A
# payload that is not little-endian CDR gets None (the caller deserializes).
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_POSE = struct.Struct("<7d")
_D = struct.Struct("<d")
_XY = struct.Struct("<2d")


def _skip_string(data: bytes, o: int) -> int:
    """The offset after the CDR string at ``o`` (aligned to 4 first)."""
    o = _align(o, 4)
    return o + 4 + _U32.unpack_from(data, o)[0]


def _string(data: bytes, o: int) -> tuple[str, int]:
    """The CDR string at ``o`` (aligned to 4 first; its length counts the
    closing NUL) and the offset after it."""
    o = _align(o, 4)
    n = _U32.unpack_from(data, o)[0]
    if o + 4 + n > len(data):
        raise struct.error("string past the end of the message")
    return bytes(data[o + 4:o + 3 + n]).decode(), o + 4 + n


def _odom_fields(data: bytes) -> tuple[int, str, tuple[float, ...], float, float] | None:
    """(stamp [ns], child_frame_id, position x y z and orientation x y z w,
    u, w) of a serialized nav_msgs/Odometry, or None if it is not
    little-endian CDR."""
    if data[:2] != b"\x00\x01":
        return None
    body = memoryview(data)[4:]
    sec, nsec = _STAMP.unpack_from(body, 0)
    o = _skip_string(body, 8)  # header.frame_id
    child, o = _string(body, o)
    o = _align(o, 8)  # pose.pose
    pose = _POSE.unpack_from(body, o)
    twist = o + 56 + 36 * 8  # after the pose's covariance
    return sec * 1_000_000_000 + nsec, child, pose, _D.unpack_from(body, twist)[0], _D.unpack_from(body, twist + 40)[0]


def odom_numbers(data: bytes) -> tuple[int, tuple[float, ...], float, float] | None:
    """(stamp [ns], position x y z and orientation x y z w, u, w) of a
    serialized nav_msgs/Odometry, or None if it is not little-endian CDR."""
    fields = _odom_fields(data)
    return None if fields is None else (fields[0], *fields[2:])


def reference_numbers(data: bytes) -> tuple[int, RefSample] | None:
    """(stamp [ns], the sample of points[0]: x, y of its transforms[0].translation,
    of its velocities[0].linear and its accelerations[0].linear, 0 where it has
    none) of a serialized trajectory_msgs/MultiDOFJointTrajectory, as
    conversions.reference_from_msg reads it; None if it is not little-endian
    CDR; ValueError if it has no point with a transform."""
    if data[:2] != b"\x00\x01":
        return None
    body = memoryview(data)[4:]
    sec, nsec = _STAMP.unpack_from(body, 0)
    o = _skip_string(body, 8)  # header.frame_id
    o = _align(o, 4)
    names = _U32.unpack_from(body, o)[0]
    o += 4
    for _ in range(names):
        o = _skip_string(body, o)
    o = _align(o, 4)
    points = _U32.unpack_from(body, o)[0]
    o = _align(o + 4, 4)
    numbers = []
    # points[0]: transforms (7 doubles each), velocities and accelerations (6 each)
    for size in (56, 48, 48) if points else ():
        count = _U32.unpack_from(body, o)[0]
        o += 4
        if count:
            o = _align(o, 8)
            numbers.append(_XY.unpack_from(body, o))
            o = _align(o + count * size, 4)
        else:
            numbers.append(None)
    if not numbers or numbers[0] is None:
        raise ValueError("reference has no point with a transform")
    (x, y), vel, acc = numbers[0], numbers[1] or (0.0, 0.0), numbers[2] or (0.0, 0.0)
    return sec * 1_000_000_000 + nsec, RefSample(x, y, vel[0], vel[1], acc[0], acc[1])


def twist_stamped_numbers(data: bytes) -> tuple[int, float, float] | None:
    """(stamp [ns], twist.linear.x, twist.angular.z) of a serialized
    geometry_msgs/TwistStamped, or None if it is not little-endian CDR."""
    if data[:2] != b"\x00\x01":
        return None
    body = memoryview(data)[4:]
    sec, nsec = _STAMP.unpack_from(body, 0)
    o = _align(_skip_string(body, 8), 8)  # header.frame_id, then twist.linear
    return sec * 1_000_000_000 + nsec, _D.unpack_from(body, o)[0], _D.unpack_from(body, o + 40)[0]


def path_numbers(data: bytes) -> tuple[int, np.ndarray] | None:
    """(stamp [ns], the poses' positions (N, 2)) of a serialized nav_msgs/Path,
    or None if it is not little-endian CDR (deserialized, a path of thousands
    of poses is six Python objects a pose)."""
    if data[:2] != b"\x00\x01":
        return None
    body = memoryview(data)[4:]
    sec, nsec = _STAMP.unpack_from(body, 0)
    o = _align(_skip_string(body, 8), 4)  # header.frame_id, then the pose count
    count = _U32.unpack_from(body, o)[0]
    o += 4
    points = np.empty((count, 2))
    unpack, skip = _XY.unpack_from, _skip_string
    for i in range(count):  # each PoseStamped: header (stamp, frame_id), then the pose (x, y first)
        o = _align(skip(body, o + 8), 8)
        points[i] = unpack(body, o)
        o += 56
    return sec * 1_000_000_000 + nsec, points


def stamp_of_cdr(data: bytes) -> int | None:
    """header.stamp [ns] of a serialized stamped message whose header comes
    first, read from its bytes; None if it is not little-endian CDR."""
    if data[:2] != b"\x00\x01":
        return None
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def path_from_cdr(data: bytes) -> tuple[int, np.ndarray]:
    """(stamp [ns], the poses' positions (N, 2)) of a serialized nav_msgs/Path
    (read from its bytes, deserialized when it is not little-endian CDR)."""
    numbers = path_numbers(data)
    if numbers is not None:
        return numbers
    msg = deserialize_message(data, Path)
    return (stamp_ns(msg.header.stamp),
            np.array([(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]).reshape(-1, 2))


def odom_input_from_cdr(data: bytes) -> tuple[OdomState, str]:
    """The OdomState and the child_frame_id of a serialized nav_msgs/Odometry
    (read from its bytes, deserialized when it is not little-endian CDR),
    checked as every node checks odometry (conversions.odom_state):
    InvalidMessage if it fails."""
    try:
        fields = _odom_fields(data)
    except (struct.error, UnicodeDecodeError) as exc:
        raise InvalidMessage(f"odometry does not decode: {exc}") from None
    if fields is None:
        msg = deserialize_message(data, Odometry)
        return odom_from_msg(msg), msg.child_frame_id
    stamp, child, (x, y, _, qx, qy, qz, qw), u, w = fields
    return odom_state(stamp, x, y, qx, qy, qz, qw, u, w), child


def odom_from_cdr(data: bytes) -> OdomState:
    """The OdomState of :func:`odom_input_from_cdr`."""
    return odom_input_from_cdr(data)[0]


def reference_from_cdr(data: bytes) -> tuple[int, RefSample]:
    """(stamp [ns], RefSample) of a serialized trajectory_msgs/MultiDOFJointTrajectory
    (read from its bytes, deserialized when it is not little-endian CDR),
    checked as every node checks a reference (conversions.reference_sample):
    InvalidMessage if it fails."""
    try:
        numbers = reference_numbers(data)
    except (ValueError, struct.error) as exc:
        raise InvalidMessage(str(exc)) from None
    if numbers is None:
        return reference_from_msg(deserialize_message(data, MultiDOFJointTrajectory))
    return reference_sample(*numbers)


def twist_stamped_from_cdr(data: bytes) -> tuple[int, float, float]:
    """(stamp [ns], twist.linear.x, twist.angular.z) of a serialized
    geometry_msgs/TwistStamped (read from its bytes, deserialized when it is
    not little-endian CDR); InvalidMessage if it does not decode."""
    try:
        numbers = twist_stamped_numbers(data)
    except struct.error as exc:
        raise InvalidMessage(f"command does not decode: {exc}") from None
    if numbers is None:
        msg = deserialize_message(data, TwistStamped)
        return stamp_ns(msg.header.stamp), msg.twist.linear.x, msg.twist.angular.z
    return numbers
