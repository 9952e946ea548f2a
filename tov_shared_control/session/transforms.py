"""The session's transform tree (tf) from its recorded topics, for Foxglove and RViz.

tf2_msgs may have no Python package (it has no PyPI wheel), so the tree is not listened to
but derived, the way ``robot_state_publisher`` derives it, from what the session records:

- ``/tf_static`` (once, latched): ``world → <URDF root>`` (identity: ``world`` is the robot
  base, docs/design.md §2), every fixed joint of the URDF (``parent → child``, its origin),
  and ``world → master_base`` (the ``master_base_rotation`` ``rRm`` of the slave);
- ``/tf``, one message per ``/slave/joint_states`` message, stamped with its header stamp:
  ``parent → child`` of every moving joint of the URDF (:mod:`tov_shared_control.link_tree`)
  at the joint positions; one per ``/object/pose`` message: ``world → object``.

The URDF is the one the slave published on ``/robot_description``; so the chain
``world → … → gripper`` at a stamp is the slave's forward kinematics at the joint state of
that stamp, i.e. ``/slave/gripper_pose`` of the same stamp (a test checks it to 1e-6 m).
Messages are serialised by rosbags' typestore (it knows tf2_msgs/msg/TFMessage), with the
receive time of the message each one is derived from as its log time.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from ..contract import (DERIVED_TYPES, JOINT_STATES, MASTER_BASE, OBJECT, OBJECT_POSE, RECORDED_TYPES,
                        ROBOT_DESCRIPTION, TF, TF_STATIC, WORLD)
from ..nodes.conversions import checked_quaternion, pose_stamped_to_matrix, time_to_nanoseconds
from ..geometry.lie import make_transform, matrices_to_quaternions, quaternion_to_matrix
from ..geometry.link_tree import LinkTree
from .bag import _typestore, message_class

TF_TYPE = DERIVED_TYPES[TF]
INPUT_TOPICS = (ROBOT_DESCRIPTION, JOINT_STATES, OBJECT_POSE)


@dataclass(frozen=True)
class Transform:
    """``parent → child`` (4x4, the child's pose in the parent) at ``stamp_ns``."""

    parent: str
    child: str
    matrix: np.ndarray
    stamp_ns: int


class TfEncoder:
    """tf2_msgs/msg/TFMessage CDR bytes, by rosbags' typestore.

    One message object per list of edges is built once and filled in place for each stamp
    (building the nested dataclasses costs more than serialising them).
    """

    def __init__(self):
        self._store = _typestore()
        self._types = self._store.types
        self._templates: dict[tuple[tuple[str, str], ...], Any] = {}

    def _template(self, edges: tuple[tuple[str, str], ...]):
        template = self._templates.get(edges)
        if template is None:
            t = self._types
            template = self._templates[edges] = t[TF_TYPE](transforms=[t["geometry_msgs/msg/TransformStamped"](
                header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                frame_id=parent),
                child_frame_id=child,
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
                for parent, child in edges])
        return template

    def encode_arrays(self, edges: tuple[tuple[str, str], ...], translations: np.ndarray, quaternions: np.ndarray,
                      stamp_ns: int) -> bytes:
        """One message: ``edges[i] = (parent, child)`` at ``translations[i]``, ``quaternions[i]`` (x, y, z, w)."""
        message = self._template(edges)
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        for stamped, (x, y, z), (qx, qy, qz, qw) in zip(message.transforms, translations.tolist(),
                                                       quaternions.tolist()):
            stamped.header.stamp.sec, stamped.header.stamp.nanosec = sec, nanosec
            translation, rotation = stamped.transform.translation, stamped.transform.rotation
            translation.x, translation.y, translation.z = x, y, z
            rotation.x, rotation.y, rotation.z, rotation.w = qx, qy, qz, qw
        return bytes(self._store.serialize_cdr(message, TF_TYPE))

    def encode(self, transforms: Sequence[Transform]) -> bytes:
        """One message of ``transforms`` (stamped with the first one's stamp)."""
        matrices = np.array([t.matrix for t in transforms])
        return self.encode_arrays(tuple((t.parent, t.child) for t in transforms), matrices[:, :3, 3],
                                  matrices_to_quaternions(matrices[:, :3, :3]), transforms[0].stamp_ns)


def static_transforms(tree: LinkTree, master_base_rotation: Sequence[float], stamp_ns: int) -> list[Transform]:
    """The fixed part of the tree (module docstring)."""
    transforms = [] if tree.root == WORLD else [Transform(WORLD, tree.root, np.eye(4), stamp_ns)]
    transforms += [Transform(j.parent, j.child, j.transform(np.zeros(1))[0], stamp_ns) for j in tree.fixed]
    rotation = quaternion_to_matrix(checked_quaternion(master_base_rotation, "master_base_rotation"))
    transforms.append(Transform(WORLD, MASTER_BASE, make_transform(rotation, np.zeros(3)), stamp_ns))
    return transforms


def derive_tf(records: Iterable[tuple[str, str, int, bytes]], master_base_rotation: Sequence[float]
              ) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log time ns, TFMessage CDR)`` of the tree, from a session's raw records
    ``(topic, type, receive time ns, CDR)`` (those of :data:`INPUT_TOPICS`; others are ignored).

    Joint states before the first ``/robot_description`` are kept until it arrives; without
    one, only ``world → object`` is derived. Joint states whose names do not cover the URDF's
    moving joints, and non-finite poses, are skipped.
    """
    from rclpy.serialization import deserialize_message

    encoder = TfEncoder()
    tree: LinkTree | None = None
    states: list[tuple[int, int, tuple[str, ...], list[float]]] = []  # (receive, stamp, names, positions)
    for topic, _, t_ns, data in records:
        if topic not in INPUT_TOPICS:
            continue
        message = deserialize_message(data, message_class(RECORDED_TYPES[topic]))
        if topic == ROBOT_DESCRIPTION and tree is None:
            tree = LinkTree.from_urdf_text(message.data)
            yield TF_STATIC, t_ns, encoder.encode(static_transforms(tree, master_base_rotation, t_ns))
        elif topic == JOINT_STATES:
            state = joint_state(message, t_ns)
            if state is not None:
                states.append(state)
        elif topic == OBJECT_POSE:
            data = object_message(encoder, message)
            if data is not None:
                yield TF, t_ns, data
    if tree is None:
        return
    yield from joint_messages(tree, states, encoder)


def joint_state(message, t_ns: int) -> tuple[int, int, tuple[str, ...], list[float]] | None:
    """``(receive ns, stamp ns, names, positions)`` of a JointState message, or None if its names
    and positions do not pair up."""
    if len(message.name) != len(message.position):
        return None
    return t_ns, time_to_nanoseconds(message.header.stamp), tuple(message.name), list(message.position)


def object_message(encoder: TfEncoder, message) -> bytes | None:
    """The ``/tf`` message ``world → object`` of an object pose (PoseStamped), or None if not finite."""
    try:
        pose = pose_stamped_to_matrix(message)
    except ValueError:
        return None
    stamp = time_to_nanoseconds(message.header.stamp)
    return encoder.encode([Transform(message.header.frame_id or WORLD, OBJECT, pose, stamp)])


def joint_messages(tree: LinkTree, states, encoder: TfEncoder) -> Iterator[tuple[str, int, bytes]]:
    """The ``/tf`` messages of the joint states (:func:`joint_state`), batched per run of identical
    joint names."""
    needed = {j.name for j in tree.moving}
    edges = tuple((j.parent, j.child) for j in tree.moving)
    start = 0
    while start < len(states):
        names = states[start][2]
        end = start
        while end < len(states) and states[end][2] == names:
            end += 1
        run = states[start:end]
        positions = np.array([s[3] for s in run], dtype=float)
        if needed <= set(names) and np.all(np.isfinite(positions)):
            moving = tree.moving_transforms({name: positions[:, i] for i, name in enumerate(names)})
            matrices = np.stack([m for _, m in moving], axis=1)  # (N, joints, 4, 4)
            translations, quaternions = matrices[..., :3, 3], matrices_to_quaternions(matrices[..., :3, :3])
            for k, (t_ns, stamp, _, _) in enumerate(run):
                yield TF, t_ns, encoder.encode_arrays(edges, translations[k], quaternions[k], stamp)
        start = end


def add_tf_to_bag(writer, master_base_rotation: Sequence[float]) -> int:
    """Derive the tree from what ``writer`` (a :class:`~.bag.BagWriter`) has written so far and
    append it; returns the number of messages added. Call before ``writer.close()``."""
    import warnings

    from .bag import IncompleteBagWarning, default_qos, read_raw

    writer.flush()  # every message written so far is in a complete chunk on disk
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)  # still open: no metadata yet
        derived = list(derive_tf(read_raw(writer.path, INPUT_TOPICS), master_base_rotation))
    for topic in sorted({topic for topic, _, _ in derived}):
        writer.add_topic(topic, DERIVED_TYPES[topic], [default_qos(topic)])
    for topic, t_ns, data in derived:
        writer.write(topic, t_ns, data)
    return len(derived)
