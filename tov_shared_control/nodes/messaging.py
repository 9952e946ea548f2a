"""The hot messages as CDR bytes: pre-built templates filled in place, and raw decoding.

At 1 kHz the cost of building a Python message object and letting rclpy serialise it (or
deserialise one on arrival) dominates a node's cycle. The device-rate topics
(``/master/pose``, ``/master/twist``, ``/operator/wrench``, ``/master/cue_wrench``,
``/slave/gripper_pose``, ``/slave/joint_states``, ``/tov/cost``) are therefore published as serialized
bytes (``Publisher.publish(bytes)``) and received with ``raw=True`` subscriptions. The wire
format is unchanged: the same message types, the same CDR any other node sends and reads.

CDR (XCDR1, little endian, as Fast DDS writes it): a 4-byte encapsulation header
``00 01 00 00``, then the fields in order, each aligned to its own size counted from the end
of that header; a string is a ``uint32`` length (with the terminating NUL), the bytes and the
NUL; a sequence is a ``uint32`` count and its elements. A message with a fixed ``frame_id`` and
fixed-size fields has a fixed layout, so :class:`StampedTemplate` serialises one message once
(rclpy's own serializer, so the layout is rclpy's) and afterwards only writes the stamp and the
numbers with ``struct.pack_into`` at the offsets found in it. :class:`JointStateTemplate`
does the same for fixed joint names, :class:`FloatsTemplate` for a message of numbers only.

Decoding (:func:`decode_stamped`, :func:`decode_joint_state`) walks the header (its
``frame_id`` has any length) and reads the numbers with ``struct.unpack_from``. Anything it
does not take as valid — another encapsulation, a truncated buffer, a non-finite number, a
quaternion the conversions would refuse — is handed to the message-object path
(:func:`deserialize` + :mod:`.conversions`), which raises the same ``ValueError`` as before, so
a fault reads the same whichever path saw it.
"""
from __future__ import annotations

import math
import struct
from typing import Sequence

from rclpy.serialization import deserialize_message, serialize_message

from ..geometry.path import QUATERNION_NORM_TOLERANCE

LITTLE_ENDIAN_CDR = b"\x00\x01"
NANOSECONDS = 1_000_000_000
_STAMP = struct.Struct("<iI")
_HEADER = struct.Struct("<iII")  # stamp sec, nanosec, frame_id length
_COUNT = struct.Struct("<I")
_ORIGIN = 4  # alignment counts from the end of the encapsulation header


def _aligned(offset: int, size: int) -> int:
    return _ORIGIN + (offset - _ORIGIN + size - 1) // size * size


class StampedTemplate:
    """One ``*Stamped`` message type with a fixed frame: ``fill(stamp_ns, values)`` -> CDR bytes.

    ``count`` float64 fields end the message (``Pose``: position x, y, z and quaternion x, y, z,
    w; ``Twist``: linear, angular; ``Wrench``: force, torque).
    """

    def __init__(self, message_type: type, frame_id: str, count: int):
        message = message_type()
        message.header.frame_id = frame_id
        data = serialize_message(message)
        self._buffer = bytearray(data)
        self._values = struct.Struct(f"<{count}d")
        self._offset = len(data) - self._values.size
        if data[:2] != LITTLE_ENDIAN_CDR or self._offset != _aligned(_ORIGIN + _HEADER.size + len(frame_id) + 1, 8):
            raise RuntimeError(f"unexpected CDR layout of {message_type.__name__}")

    def fill(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        sec, nanosec = divmod(stamp_ns, NANOSECONDS)
        _STAMP.pack_into(self._buffer, _ORIGIN, sec, nanosec)
        self._values.pack_into(self._buffer, self._offset, *values)
        return bytes(self._buffer)


class FloatsTemplate:
    """A message of ``count`` float64 fields and nothing else (``std_msgs/Float64``): ``fill(values)``."""

    def __init__(self, message_type: type, count: int):
        data = serialize_message(message_type())
        self._values = struct.Struct(f"<{count}d")
        self._buffer = bytearray(data[:_aligned(_ORIGIN, 8) + self._values.size])
        if data[:2] != LITTLE_ENDIAN_CDR or len(data) < len(self._buffer):
            raise RuntimeError(f"unexpected CDR layout of {message_type.__name__}")

    def fill(self, values: Sequence[float]) -> bytes:
        self._values.pack_into(self._buffer, _aligned(_ORIGIN, 8), *values)
        return bytes(self._buffer)


class JointStateTemplate:
    """``sensor_msgs/JointState`` with fixed ``names``, positions and velocities (no effort)."""

    def __init__(self, message_type: type, names: Sequence[str]):
        n = len(names)
        marker_q = [1.0 + k / 1024 for k in range(n)]
        marker_v = [-1.0 - k / 1024 for k in range(n)]
        data = serialize_message(message_type(name=list(names), position=marker_q, velocity=marker_v))
        self._values = struct.Struct(f"<{n}d")
        self._position = data.find(self._values.pack(*marker_q))
        self._velocity = data.find(self._values.pack(*marker_v))
        if data[:2] != LITTLE_ENDIAN_CDR or min(self._position, self._velocity) < 0:
            raise RuntimeError("unexpected CDR layout of JointState")
        # serialize_message pads its buffer; the message ends with the empty effort's length, and
        # strict readers (rosbags, Foxglove) refuse trailing bytes
        self._buffer = bytearray(data[:self._velocity + self._values.size + 4])

    def fill(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float]) -> bytes:
        sec, nanosec = divmod(stamp_ns, NANOSECONDS)
        _STAMP.pack_into(self._buffer, _ORIGIN, sec, nanosec)
        self._values.pack_into(self._buffer, self._position, *position)
        self._values.pack_into(self._buffer, self._velocity, *velocity)
        return bytes(self._buffer)


def _header(data: bytes) -> tuple[int, str, int]:
    """``(stamp ns, frame_id, offset after the header)``; ``struct.error``/``ValueError`` if malformed."""
    if data[:2] != LITTLE_ENDIAN_CDR:
        raise ValueError("not little-endian CDR")
    sec, nanosec, length = _HEADER.unpack_from(data, _ORIGIN)
    start = _ORIGIN + _HEADER.size
    if length < 1 or start + length > len(data):
        raise ValueError("truncated frame_id")
    frame = data[start:start + length - 1].decode()
    return sec * NANOSECONDS + nanosec, frame, start + length


def _plausible_pose(values: tuple[float, ...]) -> bool:
    """Finite, with a quaternion (last four) the conversions accept as it is."""
    if not all(math.isfinite(v) for v in values):
        return False
    norm = math.sqrt(sum(v * v for v in values[3:7]))
    return norm > 0.0 and abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE


def decode_stamped(data: bytes, count: int, pose: bool = False) -> tuple[int, str, tuple[float, ...]] | None:
    """``(stamp ns, frame_id, the last count float64)`` of a ``*Stamped`` message, or None when the
    message-object path must judge it (malformed, non-finite, or, with ``pose``, a bad quaternion)."""
    try:
        stamp, frame, offset = _header(data)
        offset = _aligned(offset, 8)
        values = struct.unpack_from(f"<{count}d", data, offset)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    if offset + 8 * count != len(data):
        return None
    if pose and not _plausible_pose(values):
        return None
    if not pose and not all(math.isfinite(v) for v in values):
        return None
    return stamp, frame, values


def decode_joint_state(data: bytes) -> tuple[int, tuple[str, ...], tuple[float, ...]] | None:
    """``(stamp ns, names, positions)`` of a JointState with finite positions, or None (as above)."""
    try:
        stamp, _, offset = _header(data)
        offset = _aligned(offset, 4)
        (count,) = _COUNT.unpack_from(data, offset)
        offset += 4
        names = []
        for _ in range(count):
            offset = _aligned(offset, 4)
            (length,) = _COUNT.unpack_from(data, offset)
            if length < 1 or offset + 4 + length > len(data):
                return None
            names.append(data[offset + 4:offset + 3 + length].decode())
            offset += 4 + length
        offset = _aligned(offset, 4)
        (n,) = _COUNT.unpack_from(data, offset)
        position = struct.unpack_from(f"<{n}d", data, _aligned(offset + 4, 8)) if n else ()
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    if n != count or not all(math.isfinite(v) for v in position):
        return None
    return stamp, tuple(names), position


def deserialize(data: bytes, message_type: type):
    """The message object of ``data`` (the path that judges what the raw decoders leave)."""
    return deserialize_message(data, message_type)
