"""The cell's URDF: the robot file with a ``world`` root, the ``tcp`` link and, for a part in hand,
the ``part`` link (:func:`cell_urdf`); and the two boxes that join bodies which do not touch: the
bracket from the flange to a spindle on it (:func:`bracket`) and the fixture from the flange to a
part in hand (:func:`fixture`).

Frames: the tool frame's z axis is the spindle axis, pointing from the free end of the abrasive
into the spindle; its origin (the TCP) is at mid-length of the abrasive.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from robotpolish.cell.spec import Pose
from robotpolish.errors import RobotError
from robotpolish.model.robots import RobotDefinition
from robotpolish.model.robots import urdf_text as robot_urdf_text

TCP_FRAME = "tcp"
PART_FRAME = "part"  # part frame on the flange of a part-in-hand cell
WORLD = "world"
FIXTURE_GAP = 0.001  # [m] the fixture box stops this short of the part's bounding box
BRACKET_WIDTH = 0.06  # [m] square section of the flange-to-spindle bracket box
BRACKET_MIN_GAP = 0.005  # [m] no bracket when the spindle body is closer than this to the flange


def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def se3(pose: Pose) -> pin.SE3:
    return pin.SE3(pose.rotation, np.asarray(pose.xyz, dtype=float))


def _link(joint: ET.Element, tag: str, robot: RobotDefinition) -> str:
    """The link named by a URDF joint's ``<parent>`` or ``<child>`` element."""
    e = joint.find(tag)
    name = None if e is None else e.get("link")
    if name is None:
        raise RobotError(f"the URDF's joint {joint.get('name')!r} has no {tag} link", robot.urdf)
    return name


def cell_urdf(robot: RobotDefinition, base: Pose, mount: Pose | None, *, tool_pose: Pose | None = None,
              part_mount: Pose | None = None) -> str:
    """The robot URDF with the ``world`` root at ``base`` and the ``tcp`` link at ``mount`` on the
    flange; for a part in hand (``mount`` None, ``tool_pose`` and ``part_mount`` given) the ``tcp``
    link on ``world`` at ``tool_pose`` and a ``part`` link on the flange at ``part_mount``."""
    if (mount is None) == (tool_pose is None) or (tool_pose is None) != (part_mount is None):
        raise ValueError("cell_urdf: give mount, or tool_pose and part_mount")
    root = ET.fromstring(robot_urdf_text(robot))
    links = {l.get("name", ""): l for l in root.findall("link")}
    joints = root.findall("joint")
    for name in (TCP_FRAME, PART_FRAME):
        if name in links:
            raise RobotError(f"the URDF already has a link named {name!r}", robot.urdf)
    for j in joints:
        if j.get("name") in ("world_to_base", "tool_mount", "part_mount"):
            raise RobotError(f"the URDF already has a joint named {j.get('name')!r}", robot.urdf)
    children = {_link(j, "child", robot) for j in joints}
    roots = [n for n in links if n not in children]
    base_M = se3(base)
    robot_root = roots[0]
    if robot_root == WORLD:
        # e.g. example-robot-data's UR URDFs: drop their world link, fold its fixed joint into the base
        out = [j for j in joints if _link(j, "parent", robot) == WORLD]
        if len(out) != 1 or out[0].get("type") != "fixed":
            raise RobotError("the URDF's 'world' link must have exactly one fixed child joint", robot.urdf)
        o = out[0].find("origin")
        xyz = np.array([float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
        rpy = np.array([float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()])
        base_M = base_M * pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
        robot_root = _link(out[0], "child", robot)
        root.remove(out[0])
        root.remove(links[WORLD])
    ET.SubElement(root, "link", name=WORLD)
    j = ET.SubElement(root, "joint", name="world_to_base", type="fixed")
    ET.SubElement(j, "parent", link=WORLD)
    ET.SubElement(j, "child", link=robot_root)
    ET.SubElement(j, "origin", xyz=_fmt(base_M.translation), rpy=_fmt(pin.rpy.matrixToRpy(base_M.rotation)))
    ET.SubElement(root, "link", name=TCP_FRAME)
    j = ET.SubElement(root, "joint", name="tool_mount", type="fixed")
    ET.SubElement(j, "parent", link=robot.flange if tool_pose is None else WORLD)
    ET.SubElement(j, "child", link=TCP_FRAME)
    at = mount if tool_pose is None else tool_pose
    assert at is not None  # one of the two (checked above)
    ET.SubElement(j, "origin", xyz=_fmt(at.xyz), rpy=_fmt(at.rpy))
    if part_mount is not None:
        ET.SubElement(root, "link", name=PART_FRAME)
        j = ET.SubElement(root, "joint", name="part_mount", type="fixed")
        ET.SubElement(j, "parent", link=robot.flange)
        ET.SubElement(j, "child", link=PART_FRAME)
        ET.SubElement(j, "origin", xyz=_fmt(part_mount.xyz), rpy=_fmt(part_mount.rpy))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


# --------------------------------------------------------------------------- build


def fixture(mount: Pose, shape, local: pin.SE3):
    """Fixture box of a part in hand, in the part frame: (placement, length), from the flange
    origin along the line to the centre of the part's bounding box, ending ``FIXTURE_GAP`` before
    that box (so it holds the part from behind without touching its surface); None when the
    flange is inside the box or closer to it than the gap."""
    shape.computeLocalAABB()
    lo = local.act(np.asarray(shape.aabb_local.min_, dtype=float))
    hi = local.act(np.asarray(shape.aabb_local.max_, dtype=float))
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    pf = se3(mount).inverse().translation  # flange origin in the part frame
    c = (lo + hi) / 2
    d = c - pf
    # entry of the segment pf -> c into the box [lo, hi] (slab method)
    t_in = 0.0
    for k in range(3):
        if abs(d[k]) > 1e-12:
            t0, t1 = (lo[k] - pf[k]) / d[k], (hi[k] - pf[k]) / d[k]
            t_in = max(t_in, min(t0, t1))
        elif not lo[k] <= pf[k] <= hi[k]:
            return None
    length = float(t_in * np.linalg.norm(d)) - FIXTURE_GAP
    if length <= 0:
        return None
    z = d / np.linalg.norm(d)
    x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return pin.SE3(R, pf + z * length / 2), length


def bracket(mount: Pose, z0: float, z1: float, spindle_radius: float):
    """Box from the flange origin to the spindle body axis, in the tcp frame: (placement, length).

    None when the spindle body already reaches the flange (closer than ``BRACKET_MIN_GAP``).
    """
    M = se3(mount).inverse()  # flange in the tcp frame
    pf = M.translation
    c = np.array([0.0, 0.0, np.clip(pf[2], z0, z1)])
    radial = np.hypot(pf[0], pf[1])
    gap = (radial - spindle_radius) if z0 <= pf[2] <= z1 else np.linalg.norm(pf - c) - (
        spindle_radius if radial > spindle_radius else 0.0)
    if gap < BRACKET_MIN_GAP:
        return None
    d = c - pf
    length = float(np.linalg.norm(d))
    z = d / length
    x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return pin.SE3(R, (pf + c) / 2), length


# --------------------------------------------------------------------------- checks

