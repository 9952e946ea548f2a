"""ROS messages <-> numpy (no logic beyond validation).

Conventions (docs/design.md §2): poses are 4x4 homogeneous transforms, quaternions are
``(x, y, z, w)``, twists are ``(linear, angular)`` and wrenches ``(force, torque)``
6-vectors. Every conversion from a message validates its numbers: a non-finite value, or a
quaternion that is zero or whose norm is off 1 by more than ``QUATERNION_NORM_TOLERANCE``,
raises a ``ValueError`` whose message says which field is wrong.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import (Point, Pose, PoseStamped, Quaternion, Twist, TwistStamped,
                               Vector3, Wrench, WrenchStamped)
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState

from ..contract import OBJECT_PATH, WORLD
from ..geometry.kinematics import RobotModel
from ..geometry.lie import make_transform, matrix_to_quaternion, quaternion_to_matrix
from ..geometry.path import QUATERNION_NORM_TOLERANCE, ObjectPath

NANOSECONDS = 1_000_000_000


# -- validation -----------------------------------------------------------------------------
def _finite(values: Sequence[float], what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{what}: non-finite value {array.tolist()}")
    return array


def checked_quaternion(quaternion_xyzw: Sequence[float], what: str = "orientation") -> np.ndarray:
    """``quaternion_xyzw`` normalised, or ``ValueError`` if non-finite, zero or far from unit."""
    q = _finite(quaternion_xyzw, what)
    norm = float(np.linalg.norm(q))
    if norm == 0.0:
        raise ValueError(f"{what}: zero quaternion")
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueError(f"{what}: quaternion norm {norm:.6g} is not 1 (x, y, z, w expected)")
    return q / norm


# -- vectors ----------------------------------------------------------------------------------
def vector3_to_numpy(vector: Vector3 | Point, what: str = "vector") -> np.ndarray:
    return _finite([vector.x, vector.y, vector.z], what)


def numpy_to_vector3(values: np.ndarray) -> Vector3:
    x, y, z = (float(v) for v in values)
    return Vector3(x=x, y=y, z=z)


# -- poses ------------------------------------------------------------------------------------
def pose_to_matrix(pose: Pose, what: str = "pose") -> np.ndarray:
    """4x4 transform of a ``geometry_msgs/Pose``."""
    position = _finite([pose.position.x, pose.position.y, pose.position.z], f"{what}.position")
    o = pose.orientation
    quaternion = checked_quaternion([o.x, o.y, o.z, o.w], f"{what}.orientation")
    return make_transform(quaternion_to_matrix(quaternion), position)


def matrix_to_pose(transform: np.ndarray) -> Pose:
    """``geometry_msgs/Pose`` of a 4x4 transform (quaternion with w ≥ 0)."""
    transform = _finite(transform, "transform")
    if transform.shape != (4, 4):
        raise ValueError(f"transform: expected a 4x4 matrix, got shape {transform.shape}")
    x, y, z, w = (float(v) for v in matrix_to_quaternion(transform[:3, :3]))
    px, py, pz = (float(v) for v in transform[:3, 3])
    return Pose(position=Point(x=px, y=py, z=pz), orientation=Quaternion(x=x, y=y, z=z, w=w))


def pose_stamped_to_matrix(message: PoseStamped, what: str = "pose") -> np.ndarray:
    return pose_to_matrix(message.pose, what)


def matrix_to_pose_stamped(transform: np.ndarray, frame_id: str, stamp: Time) -> PoseStamped:
    message = PoseStamped(pose=matrix_to_pose(transform))
    message.header.frame_id = frame_id
    message.header.stamp = stamp
    return message


# -- twists and wrenches ----------------------------------------------------------------------
def twist_to_numpy(twist: Twist, what: str = "twist") -> np.ndarray:
    """6-vector ``(linear, angular)``."""
    return np.concatenate([vector3_to_numpy(twist.linear, f"{what}.linear"),
                           vector3_to_numpy(twist.angular, f"{what}.angular")])


def numpy_to_twist(values: np.ndarray) -> Twist:
    values = _finite(values, "twist")
    return Twist(linear=numpy_to_vector3(values[:3]), angular=numpy_to_vector3(values[3:6]))


def twist_stamped_to_numpy(message: TwistStamped, what: str = "twist") -> np.ndarray:
    return twist_to_numpy(message.twist, what)


def numpy_to_twist_stamped(values: np.ndarray, frame_id: str, stamp: Time) -> TwistStamped:
    message = TwistStamped(twist=numpy_to_twist(values))
    message.header.frame_id = frame_id
    message.header.stamp = stamp
    return message


def wrench_to_numpy(wrench: Wrench, what: str = "wrench") -> np.ndarray:
    """6-vector ``(force, torque)``."""
    return np.concatenate([vector3_to_numpy(wrench.force, f"{what}.force"),
                           vector3_to_numpy(wrench.torque, f"{what}.torque")])


def wrench_stamped_to_numpy(message: WrenchStamped, what: str = "wrench") -> np.ndarray:
    return wrench_to_numpy(message.wrench, what)


def numpy_to_wrench_stamped(values: np.ndarray, frame_id: str, stamp: Time) -> WrenchStamped:
    values = _finite(values, "wrench")
    message = WrenchStamped(wrench=Wrench(force=numpy_to_vector3(values[:3]),
                                          torque=numpy_to_vector3(values[3:6])))
    message.header.frame_id = frame_id
    message.header.stamp = stamp
    return message


# -- time -------------------------------------------------------------------------------------
# rclpy.time.Time.from_msg(stamp).nanoseconds and Time(nanoseconds=n).to_msg() compute the same
# (tested), but build a clock-typed C object per call: two to six times the cost of this arithmetic on
# every message of the device-rate topics, and an rclpy import for the offline tools.
def time_to_nanoseconds(stamp: Time) -> int:
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def nanoseconds_to_time(nanoseconds: int) -> Time:
    sec, nanosec = divmod(int(nanoseconds), NANOSECONDS)
    return Time(sec=sec, nanosec=nanosec)


# -- paths and joint states -------------------------------------------------------------------
def path_to_object_path(message: Path, source: str = OBJECT_PATH) -> ObjectPath:
    """``ObjectPath`` through the poses of a ``nav_msgs/Path`` (piecewise geodesic)."""
    if not message.poses:
        raise ValueError(f"{source}: empty path")
    poses = np.array([pose_to_matrix(p.pose, f"{source}.poses[{i}]") for i, p in enumerate(message.poses)])
    return ObjectPath.from_poses(poses, message.header.frame_id or WORLD, source)


def object_path_to_path(path: ObjectPath, stamp: Time) -> Path:
    """``nav_msgs/Path`` of the waypoints of ``path`` (frame ``path.frame_id``)."""
    message = Path()
    message.header.frame_id = path.frame_id
    message.header.stamp = stamp
    message.poses = [matrix_to_pose_stamped(pose, path.frame_id, stamp) for pose in path.waypoint_poses()]
    return message


def joint_state_to_q(message: JointState, robot: RobotModel, what: str = "joint_states") -> np.ndarray:
    """Joint positions ordered as ``robot.joint_names``; extra joints are ignored."""
    if len(message.position) != len(message.name):
        raise ValueError(f"{what}: {len(message.name)} names but {len(message.position)} positions")
    index = {name: i for i, name in enumerate(message.name)}
    missing = [name for name in robot.joint_names if name not in index]
    if missing:
        raise ValueError(f"{what}: missing joint {missing[0]!r}")
    return _finite([message.position[index[name]] for name in robot.joint_names], f"{what}.position")


def q_to_joint_state(names: Sequence[str], q: np.ndarray, stamp: Time,
                     velocity: np.ndarray | None = None) -> JointState:
    """``sensor_msgs/JointState`` with ``names``, positions ``q`` and, if given, velocities."""
    q = _finite(q, "joint_states.position")
    if len(names) != q.size:
        raise ValueError(f"joint_states: {len(names)} names but {q.size} positions")
    message = JointState(name=list(names), position=[float(v) for v in q])
    if velocity is not None:
        message.velocity = [float(v) for v in _finite(velocity, "joint_states.velocity")]
    message.header.stamp = stamp
    return message
