"""The link tree of a URDF: every link's transform from its parent, for a transform tree (tf).

Read straight from the URDF's XML (independently of Pinocchio, so that the transform tree
and :class:`~.kinematics.RobotModel` check each other). Each URDF joint ``i`` joins its
parent link to its child link by

    parentTchild(q_i) = O_i · M(q_i),     O_i = Trans(xyz) · Rz(yaw) Ry(pitch) Rx(roll)

(``<origin xyz rpy>``: fixed-axis roll, pitch, yaw), with the joint's motion about or along
its unit ``<axis>`` ``a``:

    revolute, continuous:  M(q) = Rot(a, q) = I + sin q [a]× + (1 − cos q) [a]×²     (Rodrigues)
    prismatic:             M(q) = Trans(q · a)
    fixed:                 M = I

The pose of a link in the root frame is the product of these along its chain, the
convention of docs/design.md §2 (4x4 homogeneous transforms). Fixed joints give the
tree's static transforms (``/tf_static``), the others its moving ones (``/tf``).
"""
from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..errors import InputError
from .lie import make_transform, skew

MOVING_KINDS = ("revolute", "continuous", "prismatic")
KINDS = MOVING_KINDS + ("fixed",)


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF ``rpy``: ``Rz(yaw) · Ry(pitch) · Rx(roll)``."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class TreeJoint:
    """One URDF joint: ``parent`` link → ``child`` link."""

    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) O_i
    axis: np.ndarray  # (3,) unit axis in the child frame (unused for fixed joints)

    def transform(self, q: np.ndarray) -> np.ndarray:
        """``parentTchild`` at joint values ``q`` (N,) -> (N, 4, 4)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        motion = np.tile(np.eye(4), (q.size, 1, 1))
        if self.kind == "prismatic":
            motion[:, :3, 3] = q[:, None] * self.axis
        elif self.kind != "fixed":
            k = skew(self.axis)
            motion[:, :3, :3] += np.sin(q)[:, None, None] * k + (1.0 - np.cos(q))[:, None, None] * (k @ k)
        return self.origin @ motion


class LinkTree:
    """The links and joints of one URDF, rooted at its only parentless link."""

    def __init__(self, name: str, root: str, joints: Sequence[TreeJoint]):
        self.name = name
        self.root = root
        self.joints = tuple(joints)
        self.moving = tuple(j for j in self.joints if j.kind in MOVING_KINDS)
        self.fixed = tuple(j for j in self.joints if j.kind == "fixed")
        self.links = (root,) + tuple(j.child for j in self.joints)
        self._parent_joint = {j.child: j for j in self.joints}

    @classmethod
    def from_urdf_text(cls, text: str, source: str = "robot_description") -> "LinkTree":
        try:
            robot = ElementTree.fromstring(text)
        except ElementTree.ParseError as error:
            raise InputError(source, "", f"not XML ({error})") from None
        if robot.tag != "robot":
            raise InputError(source, "", f"root element <{robot.tag}>, expected <robot>")
        links = [link.get("name") for link in robot.findall("link")]
        joints = [_parse_joint(element, source) for element in robot.findall("joint")]
        children = {j.child for j in joints}
        unknown = [name for j in joints for name in (j.parent, j.child) if name not in links]
        if unknown:
            raise InputError(source, "", f"joint refers to unknown link {unknown[0]!r}")
        if len(children) != len(joints):
            raise InputError(source, "", "a link is the child of two joints")
        roots = [name for name in links if name not in children]
        if len(roots) != 1:
            raise InputError(source, "", f"expected one root link, found {roots}")
        return cls(robot.get("name", "robot"), roots[0], _depth_first(roots[0], joints))

    def chain(self, link: str) -> list[TreeJoint]:
        """The joints from the root to ``link``, root first."""
        if link not in self.links:
            raise ValueError(f"link {link!r} is not in the tree (links: {', '.join(self.links)})")
        joints = []
        while link != self.root:
            joint = self._parent_joint[link]
            joints.append(joint)
            link = joint.parent
        return joints[::-1]

    def moving_transforms(self, positions: Mapping[str, np.ndarray]) -> list[tuple[TreeJoint, np.ndarray]]:
        """``(joint, parentTchild (N, 4, 4))`` of every moving joint at ``positions[name]`` (N,)."""
        missing = [j.name for j in self.moving if j.name not in positions]
        if missing:
            raise ValueError(f"joint positions: missing joint {missing[0]!r}")
        return [(j, j.transform(positions[j.name])) for j in self.moving]

    def pose(self, link: str, positions: Mapping[str, float]) -> np.ndarray:
        """``rootTlink`` (4, 4) at one set of joint positions."""
        pose = np.eye(4)
        for joint in self.chain(link):
            pose = pose @ joint.transform(np.atleast_1d(positions.get(joint.name, 0.0)))[0]
        return pose


def _vector(element, attribute: str, default: str, source: str, where: str) -> np.ndarray:
    text = element.get(attribute, default) if element is not None else default
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.array([])
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise InputError(source, where, f"{attribute}: expected 3 numbers, got {text!r}")
    return values


def _parse_joint(element, source: str) -> TreeJoint:
    name = element.get("name", "")
    where = f"joint {name}"
    kind = element.get("type", "")
    if kind not in KINDS:
        raise InputError(source, where, f"type {kind!r} is not supported (supported: {', '.join(KINDS)})")
    parent, child = element.find("parent"), element.find("child")
    if parent is None or child is None:
        raise InputError(source, where, "needs a <parent link> and a <child link>")
    origin = element.find("origin")
    xyz = _vector(origin, "xyz", "0 0 0", source, where)
    rpy = _vector(origin, "rpy", "0 0 0", source, where)
    axis = _vector(element.find("axis"), "xyz", "1 0 0", source, where)
    if kind != "fixed":
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise InputError(source, where, "axis: zero vector")
        axis = axis / norm
    return TreeJoint(name, kind, parent.get("link", ""), child.get("link", ""),
                     make_transform(rpy_to_matrix(*rpy), xyz), axis)


def _depth_first(root: str, joints: list[TreeJoint]) -> list[TreeJoint]:
    """Joints ordered parent before child (from ``root``); joints not reached are dropped."""
    by_parent: dict[str, list[TreeJoint]] = {}
    for joint in joints:
        by_parent.setdefault(joint.parent, []).append(joint)
    ordered, stack = [], [root]
    while stack:
        for joint in reversed(by_parent.get(stack.pop(), [])):
            ordered.append(joint)
            stack.append(joint.child)
    return ordered
