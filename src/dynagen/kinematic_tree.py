"""Kinematic trees of rigid bodies: read from URDF, built from DH tables, written back as URDF.

A :class:`KinematicTree` is plain data (numbers kept exact as :class:`fractions.Fraction` where the
description wrote them as decimals): links with their inertials, joints with their origins, axes and
limits. :mod:`dynagen.symbolic.newton_euler` derives a tree's dynamics; this module only reads,
checks and writes descriptions, with the standard library and numpy (no sympy), so the runtime
and the tests can use it too.

What is supported, and refused with :class:`dynagen.errors.RobotDescriptionError` naming the element
otherwise: revolute, continuous, prismatic and fixed joints; origins (``xyz``, ``rpy``); axes of any
non-zero length (normalized); full inertia tensors at their inertial origins; joint limits (position,
velocity, effort). Floating, planar and mimic joints, a link with two parents, a closed loop and an
inertia that is not positive definite or breaks the triangle inequality are refused; a mimic joint
(or any joint) can be locked at a position instead (``locked=``), which makes it fixed. Closed chains
go through :meth:`dynagen.authoring.System.constraint`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path

import numpy as np

from .errors import RobotDescriptionError

__all__ = ["Inertial", "Link", "Joint", "KinematicTree", "DHRow", "MOVING", "rpy_matrix"]

#: Joint types that carry a coordinate.
MOVING = ("revolute", "continuous", "prismatic")
_SUPPORTED = MOVING + ("fixed",)
_REFUSED = {"floating": "a floating base (6 coordinates)", "planar": "a planar joint (3 coordinates)"}


def _fractions(text: str | None, n: int, what: str, default=None) -> tuple:
    if text is None:
        if default is None:
            raise RobotDescriptionError(f"{what} is missing")
        return default
    parts = text.split()
    if len(parts) != n:
        raise RobotDescriptionError(f"{what} = {text!r}: expected {n} numbers")
    try:
        out = tuple(Fraction(p) for p in parts)
    except (ValueError, ZeroDivisionError):
        raise RobotDescriptionError(f"{what} = {text!r}: not numbers") from None
    return out


def _fraction(text: str | None, what: str, default=None) -> Fraction | None:
    if text is None:
        return default
    try:
        return Fraction(text.strip())
    except (ValueError, ZeroDivisionError):
        raise RobotDescriptionError(f"{what} = {text!r}: not a number") from None


def rpy_matrix(rpy) -> np.ndarray:
    """Rotation of URDF roll-pitch-yaw angles: ``Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes x, y, z)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp_, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
                     [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
                     [-sp_, cp * sr, cp * cr]])


@dataclass(frozen=True)
class Inertial:
    """Mass properties of one link.

    Attributes
    ----------
    mass : Fraction
        [kg], > 0.
    xyz, rpy : tuple of 3 Fraction
        The inertial frame in the link frame: centre of mass [m] and orientation [rad].
    inertia : tuple of 6 Fraction
        ``(ixx, ixy, ixz, iyy, iyz, izz)`` [kg m^2] about the centre of mass, in the inertial frame.
    """

    mass: Fraction
    xyz: tuple = (Fraction(0),) * 3
    rpy: tuple = (Fraction(0),) * 3
    inertia: tuple = (Fraction(0),) * 6

    def tensor(self) -> np.ndarray:
        """The inertia about the centre of mass in the inertial frame, (3, 3) [kg m^2]."""
        ixx, ixy, ixz, iyy, iyz, izz = (float(v) for v in self.inertia)
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    def tensor_in_link(self) -> np.ndarray:
        """The inertia about the centre of mass, axes of the link frame: ``R I R^T``."""
        R = rpy_matrix(self.rpy)
        return R @ self.tensor() @ R.T

    def check(self, link: str) -> None:
        """Refuse a mass <= 0, or an inertia that is not positive definite or breaks the triangle inequality."""
        if not self.mass > 0:
            raise RobotDescriptionError(f"link {link!r}: mass {float(self.mass)!r} kg must be > 0 (a link "
                                        "without <inertial>, or with zero mass and inertia, is massless)")
        I = self.tensor()
        ev = np.linalg.eigvalsh(I)
        if ev.min() <= 0:
            raise RobotDescriptionError(f"link {link!r}: inertia {[float(v) for v in self.inertia]} (ixx, ixy, "
                                        f"ixz, iyy, iyz, izz) is not positive definite (principal moments "
                                        f"{ev.tolist()})")
        a, b, c = ev
        # Principal moments of a real body satisfy each <= the sum of the other two (rounding of the file
        # aside: a relative slack of 1e-9 admits a thin rod written with 9 digits).
        slack = 1e-9 * ev.sum()
        if c > a + b + slack:
            raise RobotDescriptionError(f"link {link!r}: inertia {[float(v) for v in self.inertia]} breaks the "
                                        f"triangle inequality: principal moments {ev.tolist()}, "
                                        f"{c} > {a} + {b}; no rigid body has these")


@dataclass(frozen=True)
class Link:
    """One rigid body. ``inertial`` is ``None`` for a massless link (a frame)."""

    name: str
    inertial: Inertial | None = None


@dataclass(frozen=True)
class Joint:
    """One joint: ``child``'s frame is ``parent``'s moved by the origin, then by the joint's motion.

    Attributes
    ----------
    name, kind, parent, child : str
        ``kind`` one of revolute, continuous, prismatic, fixed.
    xyz, rpy : tuple of 3 Fraction
        The joint's origin in the parent frame [m], [rad].
    axis : tuple of 3 Fraction
        The motion's axis in the child frame (unit length after :meth:`KinematicTree.from_urdf`).
    lower, upper : Fraction or None
        Position limits [rad] or [m] (``None``: none; a continuous joint has none).
    velocity, effort : Fraction or None
        Speed [rad/s, m/s] and effort [N m, N] limits.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple = (Fraction(0),) * 3
    rpy: tuple = (Fraction(0),) * 3
    axis: tuple = (Fraction(1), Fraction(0), Fraction(0))
    lower: Fraction | None = None
    upper: Fraction | None = None
    velocity: Fraction | None = None
    effort: Fraction | None = None

    @property
    def moving(self) -> bool:
        return self.kind in MOVING


@dataclass(frozen=True)
class DHRow:
    """One row of a Denavit-Hartenberg table (lengths [m], angles [rad]).

    ``kind`` is ``"revolute"`` (theta is the coordinate plus ``theta``) or ``"prismatic"`` (d is the
    coordinate plus ``d``). Standard convention: ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``; modified (Craig):
    ``Rx(alpha) Tx(a) Rz(theta) Tz(d)``.
    """

    a: object
    alpha: object
    d: object
    theta: object = 0
    kind: str = "revolute"
    inertial: Inertial | None = None
    lower: object = None
    upper: object = None
    velocity: object = None
    effort: object = None


@dataclass(frozen=True)
class KinematicTree:
    """Links and joints of an open kinematic tree with one root.

    Attributes
    ----------
    name : str
    links : tuple of Link
    joints : tuple of Joint
        In the order they were declared; :meth:`moving_joints` is the coordinates' order.
    source : str
        Where it came from (a file name or ``"DH table"``), for the report.
    massless : tuple of str
        Links declared without an inertial (the report names them).
    """

    name: str
    links: tuple
    joints: tuple
    source: str = ""
    massless: tuple = field(default=())

    def __post_init__(self):
        self._validate()

    # ------------------------------------------------------------------ checks
    def _validate(self) -> None:
        names = [l.name for l in self.links]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise RobotDescriptionError(f"{self.name}: links {dup} are declared twice")
        known = set(names)
        jnames = [j.name for j in self.joints]
        dup = sorted({n for n in jnames if jnames.count(n) > 1})
        if dup:
            raise RobotDescriptionError(f"{self.name}: joints {dup} are declared twice")
        parent_of = {}
        for j in self.joints:
            if j.kind not in _SUPPORTED:
                raise RobotDescriptionError(f"joint {j.name!r}: type {j.kind!r} is not supported (supported: "
                                            f"{', '.join(_SUPPORTED)})")
            for end in (j.parent, j.child):
                if end not in known:
                    raise RobotDescriptionError(f"joint {j.name!r}: link {end!r} is not declared (links: "
                                                f"{sorted(known)})")
            if j.child in parent_of:
                raise RobotDescriptionError(f"link {j.child!r} has two parents (joints {parent_of[j.child].name!r} "
                                            f"and {j.name!r}): a closed chain; write it as an open tree and close "
                                            "it with System.constraint")
            parent_of[j.child] = j
            if j.moving:
                n = math.sqrt(sum(float(a) ** 2 for a in j.axis))
                if n == 0:
                    raise RobotDescriptionError(f"joint {j.name!r}: axis {tuple(map(float, j.axis))} has zero "
                                                "length")
        roots = [l.name for l in self.links if l.name not in parent_of]
        if len(roots) != 1:
            # Every link has a parent only when the joints form a loop; several roots are several robots.
            what = "no root (the joints form a closed loop; close loops with System.constraint)" if not roots \
                else f"{len(roots)} roots {roots} (one robot, one tree)"
            raise RobotDescriptionError(f"{self.name}: the links have {what}")
        # A loop among non-root links: walk up from every link.
        for l in names:
            seen, cur = set(), l
            while cur in parent_of:
                if cur in seen:
                    raise RobotDescriptionError(f"{self.name}: the joints form a closed loop through link {cur!r}; "
                                                "close loops with System.constraint")
                seen.add(cur)
                cur = parent_of[cur].parent
        for l in self.links:
            if l.inertial is not None:
                l.inertial.check(l.name)

    # ------------------------------------------------------------------ structure
    @property
    def root(self) -> str:
        children = {j.child for j in self.joints}
        return next(l.name for l in self.links if l.name not in children)

    def link(self, name: str) -> Link:
        for l in self.links:
            if l.name == name:
                return l
        raise RobotDescriptionError(f"{self.name} has no link {name!r}; links: {[l.name for l in self.links]}")

    def parent_joint(self, link: str) -> Joint | None:
        for j in self.joints:
            if j.child == link:
                return j
        return None

    def children(self, link: str) -> list:
        return [j for j in self.joints if j.parent == link]

    def moving_joints(self) -> tuple:
        """The moving joints in depth-first order from the root (children in declaration order)."""
        out = []

        def walk(link):
            for j in self.children(link):
                if j.moving:
                    out.append(j)
                walk(j.child)

        walk(self.root)
        return tuple(out)

    def leaves(self) -> tuple:
        """Links without children, in depth-first order."""
        parents = {j.parent for j in self.joints}
        order = []

        def walk(link):
            if link not in parents:
                order.append(link)
            for j in self.children(link):
                walk(j.child)

        walk(self.root)
        return tuple(order)

    def locked(self, positions: dict) -> "KinematicTree":
        """A copy with the named joints fixed at the given positions (their motion folded into the origin)."""
        unknown = sorted(set(positions) - {j.name for j in self.joints})
        if unknown:
            raise RobotDescriptionError(f"{self.name}: cannot lock {unknown}: no such joints (joints: "
                                        f"{[j.name for j in self.joints]})")
        joints = []
        for j in self.joints:
            if j.name in positions:
                if not j.moving:
                    raise RobotDescriptionError(f"joint {j.name!r} is already fixed; lock only moving joints")
                joints.append(_lock(j, Fraction(str(positions[j.name]))))
            else:
                joints.append(j)
        return replace(self, joints=tuple(joints))

    # ------------------------------------------------------------------ readers
    @classmethod
    def from_urdf(cls, path, *, locked: dict | None = None) -> "KinematicTree":
        """Read a URDF file.

        Parameters
        ----------
        path : str or Path
        locked : dict of str to float, optional
            Joints to fix at a position (a gripper's fingers, a mimic joint): they become fixed joints.

        Raises
        ------
        RobotDescriptionError
            A missing file, malformed XML, or an element that is not supported (named).
        """
        path = Path(path)
        if not path.is_file():
            raise RobotDescriptionError(f"{path}: no such URDF file")
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise RobotDescriptionError(f"{path}: not well-formed XML ({exc})") from None
        return cls.from_urdf_element(root, source=path.name, locked=locked)

    @classmethod
    def from_urdf_string(cls, text: str, *, source: str = "URDF string", locked: dict | None = None):
        """Read a URDF from a string (see :meth:`from_urdf`)."""
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise RobotDescriptionError(f"{source}: not well-formed XML ({exc})") from None
        return cls.from_urdf_element(root, source=source, locked=locked)

    @classmethod
    def from_urdf_element(cls, root, *, source: str, locked: dict | None = None) -> "KinematicTree":
        if root.tag != "robot":
            raise RobotDescriptionError(f"{source}: the root element is <{root.tag}>, a URDF's is <robot>")
        name = root.get("name") or "robot"
        locked = dict(locked or {})
        links, massless = [], []
        for el in root.findall("link"):
            lname = el.get("name")
            if not lname:
                raise RobotDescriptionError(f"{source}: a <link> without a name")
            inertial = _read_inertial(el.find("inertial"), lname)
            if inertial is None:
                massless.append(lname)
            links.append(Link(lname, inertial))
        joints = []
        for el in root.findall("joint"):
            joints.append(_read_joint(el, source, locked))
        missing = sorted(set(locked) - {j.name for j in joints})
        if missing:
            raise RobotDescriptionError(f"{source}: cannot lock {missing}: no such joints")
        locked_names = set(locked)
        joints = [_lock(j, Fraction(str(locked[j.name]))) if j.name in locked_names else j for j in joints]
        for el in root.findall("transmission"):
            pass  # actuators' transmissions do not change the rigid-body model
        return cls(name, tuple(links), tuple(joints), source, tuple(massless))

    @classmethod
    def from_dh(cls, name: str, rows, *, convention: str = "standard", base: str = "base_link",
                tool: str | None = None, joint_names=None) -> "KinematicTree":
        """Build the tree of a serial arm from a Denavit-Hartenberg table.

        Parameters
        ----------
        name : str
        rows : sequence of DHRow
            One per joint, base to tip. Numbers as exact decimals (strings, ints, Fractions) or floats.
        convention : {"standard", "modified"}
            Standard (distal) DH: link i's frame sits at joint i+1, ``A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)``.
            Modified (proximal, Craig): link i's frame sits at joint i, ``A_i = Rx(alpha) Tx(a) Rz(theta) Tz(d)``.
        base, tool : str
            Names of the base link and (standard only) the frame after the last row's ``Tx(a) Rx(alpha)``.
        joint_names : sequence of str, optional
            Default ``q1 ... qn``.

        Notes
        -----
        In URDF terms every joint moves about (or along) its child frame's z axis. Standard DH places the
        joint frame of row i at ``Rz(theta_i) Tz(d_i)`` applied after the previous row's ``Tx(a) Rx(alpha)``,
        so each row's constant ``Tx(a_{i-1}) Rx(alpha_{i-1})`` becomes the origin of joint i, and a link's
        inertial (given in the DH link frame i, after ``Tx(a_i) Rx(alpha_i)``) is moved into the joint frame.
        """
        if convention not in ("standard", "modified"):
            raise RobotDescriptionError(f"DH convention must be 'standard' or 'modified', got {convention!r}")
        rows = list(rows)
        if not rows:
            raise RobotDescriptionError(f"{name}: the DH table has no rows")
        names = list(joint_names) if joint_names is not None else [f"q{k + 1}" for k in range(len(rows))]
        if len(names) != len(rows):
            raise RobotDescriptionError(f"{name}: {len(names)} joint names for {len(rows)} DH rows")
        links = [Link(base)]
        joints = []
        prev_a, prev_alpha = Fraction(0), Fraction(0)
        parent = base
        for k, (row, jn) in enumerate(zip(rows, names)):
            if row.kind not in ("revolute", "prismatic"):
                raise RobotDescriptionError(f"DH row {k + 1}: kind {row.kind!r} must be 'revolute' or 'prismatic'")
            a, alpha, d, theta = (_exact(v, f"DH row {k + 1}") for v in (row.a, row.alpha, row.d, row.theta))
            child = f"link{k + 1}"
            lim = {f: (None if getattr(row, f) is None else _exact(getattr(row, f), f"DH row {k + 1} {f}"))
                   for f in ("lower", "upper", "velocity", "effort")}
            if convention == "modified":
                # Rx(alpha_i) Tx(a_i) then Rz(theta_i) Tz(d_i): origin rotation rpy (alpha, 0, theta) with the
                # translation (a, -sin(alpha) d, cos(alpha) d) when the offset is constant.
                xyz, rpy, inertial = _modified_origin(a, alpha, d, theta, row)
                joints.append(Joint(jn, row.kind, parent, child, xyz, rpy, (Fraction(0), Fraction(0), Fraction(1)),
                                    **lim))
                links.append(Link(child, inertial))
            else:
                xyz, rpy = _standard_origin(prev_a, prev_alpha, d, theta)
                joints.append(Joint(jn, row.kind, parent, child, xyz, rpy, (Fraction(0), Fraction(0), Fraction(1)),
                                    **lim))
                links.append(Link(child, _standard_inertial(row.inertial, a, alpha)))
                prev_a, prev_alpha = a, alpha
            parent = child
        if convention == "standard":
            tool = tool or "tool"
            links.append(Link(tool))
            xyz, rpy = _standard_origin(prev_a, prev_alpha, Fraction(0), Fraction(0))
            joints.append(Joint(f"{tool}_joint", "fixed", parent, tool, xyz, rpy))
        massless = tuple(l.name for l in links if l.inertial is None)
        return cls(name, tuple(links), tuple(joints), "DH table", massless)

    # ------------------------------------------------------------------ writer
    def to_urdf(self, *, inertials: dict | None = None, friction: dict | None = None) -> str:
        """The tree as URDF text (no geometry), optionally with other inertials and joint friction.

        Parameters
        ----------
        inertials : dict of str to Inertial, optional
            Replace the named links' inertials (an identified model, say).
        friction : dict of str to (float, float), optional
            ``joint -> (damping, friction)``: viscous [N m s/rad] and Coulomb [N m], written as
            ``<dynamics damping=... friction=...>``.
        """
        inertials = dict(inertials or {})
        friction = dict(friction or {})
        out = [f'<?xml version="1.0"?>', f'<robot name="{self.name}">']
        for l in self.links:
            inert = inertials.get(l.name, l.inertial)
            if inert is None:
                out.append(f'  <link name="{l.name}"/>')
                continue
            out.append(f'  <link name="{l.name}">')
            out.append("    <inertial>")
            out.append(f'      <origin xyz="{_fmt(inert.xyz)}" rpy="{_fmt(inert.rpy)}"/>')
            out.append(f'      <mass value="{_num(inert.mass)}"/>')
            keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            out.append("      <inertia " + " ".join(f'{k}="{_num(v)}"' for k, v in zip(keys, inert.inertia)) + "/>")
            out.append("    </inertial>")
            out.append("  </link>")
        for j in self.joints:
            out.append(f'  <joint name="{j.name}" type="{j.kind}">')
            out.append(f'    <parent link="{j.parent}"/>')
            out.append(f'    <child link="{j.child}"/>')
            out.append(f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>')
            if j.moving:
                out.append(f'    <axis xyz="{_fmt(j.axis)}"/>')
                attrs = {k: getattr(j, k) for k in ("lower", "upper", "velocity", "effort")}
                if any(v is not None for v in attrs.values()):
                    out.append("    <limit " + " ".join(f'{k}="{_num(v)}"' for k, v in attrs.items()
                                                         if v is not None) + "/>")
                if j.name in friction:
                    d, f = friction[j.name]
                    out.append(f'    <dynamics damping="{_num(d)}" friction="{_num(f)}"/>')
            out.append("  </joint>")
        out.append("</robot>")
        return "\n".join(out) + "\n"


# ---------------------------------------------------------------------- helpers


def _exact(v, what) -> Fraction:
    if isinstance(v, Fraction):
        return v
    if isinstance(v, (int, str)):
        try:
            return Fraction(v)
        except (ValueError, ZeroDivisionError):
            raise RobotDescriptionError(f"{what}: {v!r} is not a number") from None
    if isinstance(v, float):
        if not math.isfinite(v):
            raise RobotDescriptionError(f"{what}: {v!r} is not finite")
        # repr is the shortest decimal that reads back as the same float: what the user wrote.
        return Fraction(repr(v))
    raise RobotDescriptionError(f"{what}: {v!r} is not a number (give ints, floats, decimal strings or Fractions)")


def _num(v) -> str:
    f = float(v)
    return repr(f) if not f.is_integer() else str(int(f)) if abs(f) < 1e15 else repr(f)


def _fmt(vals) -> str:
    return " ".join(_num(v) for v in vals)


def _origin(el, what: str) -> tuple:
    """``(xyz, rpy)`` of an element's ``<origin>`` (zeros where it or an attribute is missing)."""
    origin = el.find("origin")
    zero = (Fraction(0),) * 3
    get = (lambda k: origin.get(k)) if origin is not None else (lambda k: None)
    return (_fractions(get("xyz"), 3, f"{what} origin xyz", zero),
            _fractions(get("rpy"), 3, f"{what} origin rpy", zero))


def _read_inertial(el, link: str) -> Inertial | None:
    if el is None:
        return None
    xyz, rpy = _origin(el, f"link {link!r} inertial")
    mass_el = el.find("mass")
    if mass_el is None or mass_el.get("value") is None:
        raise RobotDescriptionError(f"link {link!r}: <inertial> without <mass value=...>")
    mass = _fraction(mass_el.get("value"), f"link {link!r} mass")
    inertia_el = el.find("inertia")
    if inertia_el is None:
        raise RobotDescriptionError(f"link {link!r}: <inertial> without <inertia>")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    vals = []
    for k in keys:
        v = inertia_el.get(k)
        if v is None:
            raise RobotDescriptionError(f"link {link!r}: <inertia> has no {k}")
        vals.append(_fraction(v, f"link {link!r} inertia {k}"))
    if mass == 0 and not any(vals):
        # URDFs write frames (a tool point, a flange) as links of zero mass and inertia: massless.
        return None
    return Inertial(mass, xyz, rpy, tuple(vals))


def _read_joint(el, source: str, locked: dict) -> Joint:
    name = el.get("name")
    kind = el.get("type")
    if not name:
        raise RobotDescriptionError(f"{source}: a <joint> without a name")
    if kind in _REFUSED:
        raise RobotDescriptionError(f"joint {name!r}: type {kind!r} ({_REFUSED[kind]}) is not supported (supported: "
                                    f"{', '.join(_SUPPORTED)}); a fixed-base arm's first joint connects to a "
                                    "fixed base link")
    if kind not in _SUPPORTED:
        raise RobotDescriptionError(f"joint {name!r}: type {kind!r} is not supported (supported: "
                                    f"{', '.join(_SUPPORTED)})")
    mimic = el.find("mimic")
    if mimic is not None and name not in locked:
        raise RobotDescriptionError(f"joint {name!r} mimics {mimic.get('joint')!r}: mimic joints are not supported; "
                                    f"lock it at a position (locked={{{name!r}: 0.0}}) or remove the <mimic>")
    parent, child = el.find("parent"), el.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise RobotDescriptionError(f"joint {name!r}: needs <parent link=...> and <child link=...>")
    xyz, rpy = _origin(el, f"joint {name!r}")
    axis_el = el.find("axis")
    axis = _fractions(axis_el.get("xyz") if axis_el is not None else None, 3, f"joint {name!r} axis",
                      (Fraction(1), Fraction(0), Fraction(0)))
    if kind in MOVING:
        n2 = sum(a * a for a in axis)
        if n2 == 0:
            raise RobotDescriptionError(f"joint {name!r}: axis {tuple(map(float, axis))} has zero length")
        norm = math.sqrt(n2)
        if abs(norm - 1) > 1e-12:
            axis = tuple(Fraction(repr(float(a) / norm)) for a in axis)
    lim = el.find("limit")
    limits = {}
    for k in ("lower", "upper", "velocity", "effort"):
        limits[k] = _fraction(lim.get(k), f"joint {name!r} limit {k}") if lim is not None else None
    if kind == "continuous":
        limits["lower"] = limits["upper"] = None
    if kind in ("revolute", "prismatic") and lim is None:
        raise RobotDescriptionError(f"joint {name!r}: a {kind} joint needs <limit> (URDF requires it; use "
                                    "type=\"continuous\" for a revolute joint without position limits)")
    lo, hi = limits["lower"], limits["upper"]
    if lo is not None and hi is not None and lo > hi:
        raise RobotDescriptionError(f"joint {name!r}: limit lower={float(lo)} > upper={float(hi)}")
    for k in ("velocity", "effort"):
        if limits[k] is not None and limits[k] < 0:
            raise RobotDescriptionError(f"joint {name!r}: limit {k}={float(limits[k])} must be >= 0")
    return Joint(name, kind, parent.get("link"), child.get("link"), xyz, rpy, axis, **limits)


def _lock(j: Joint, value: Fraction) -> Joint:
    """Joint ``j`` fixed at ``value``: its motion folded into the origin."""
    if j.kind == "prismatic":
        R = rpy_matrix(j.rpy)
        shift = R @ (np.array([float(a) for a in j.axis]) * float(value))
        xyz = tuple(Fraction(repr(float(a) + s)) if s != 0 else a for a, s in zip(j.xyz, shift))
        return replace(j, kind="fixed", xyz=xyz)
    if value == 0:
        return replace(j, kind="fixed")
    # A locked revolute joint at a non-zero angle: the rotation R_origin Rot(axis, value) as rpy.
    axis = np.array([float(a) for a in j.axis])
    c, s = math.cos(float(value)), math.sin(float(value))
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = rpy_matrix(j.rpy) @ (np.eye(3) + s * K + (1 - c) * K @ K)
    return replace(j, kind="fixed", rpy=tuple(Fraction(repr(float(v))) for v in _matrix_rpy(R)))


def _matrix_rpy(R) -> tuple:
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) < 1e-12:
        roll, yaw = math.atan2(-R[1, 2], R[1, 1]), 0.0
    else:
        roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def _standard_origin(prev_a, prev_alpha, d, theta) -> tuple:
    """Origin of a standard-DH joint frame: the previous row's Tx(a) Rx(alpha), then the offsets Rz(theta) Tz(d).

    The joint's own Rz(q) acts after the constant part. Rx(alpha) Rz(theta) in rpy form is (alpha, 0, 0)
    followed by a rotation about the new z, which URDF cannot put after the roll; so the constant theta
    offset becomes a rotation of the origin: R = Rx(alpha) Rz(theta), translation Tx(a) + Rx(alpha) Tz(d).
    """
    ca, sa = math.cos(float(prev_alpha)), math.sin(float(prev_alpha))
    R = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]]) @ _rz(float(theta))
    xyz = (prev_a, _frac_from(-sa * float(d)), _frac_from(ca * float(d)))
    return xyz, _rpy_exact(R, prev_alpha, theta)


def _modified_origin(a, alpha, d, theta, row):
    ca, sa = math.cos(float(alpha)), math.sin(float(alpha))
    R = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]]) @ _rz(float(theta))
    xyz = (a, _frac_from(-sa * float(d)), _frac_from(ca * float(d)))
    return xyz, _rpy_exact(R, alpha, theta), row.inertial


def _standard_inertial(inertial, a, alpha):
    """A link inertial given in the DH link frame (after Tx(a) Rx(alpha)), moved into the joint's child frame."""
    if inertial is None:
        return None
    ca, sa = math.cos(float(alpha)), math.sin(float(alpha))
    R = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    c = np.array([float(a), 0.0, 0.0]) + R @ np.array([float(v) for v in inertial.xyz])
    Rin = R @ rpy_matrix(inertial.rpy)
    return Inertial(inertial.mass, tuple(_frac_from(v) for v in c), tuple(_frac_from(v) for v in _matrix_rpy(Rin)),
                    inertial.inertia)


def _rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _frac_from(v: float) -> Fraction:
    return Fraction(0) if abs(v) < 1e-15 else Fraction(repr(float(v)))


def _rpy_exact(R, alpha, theta) -> tuple:
    if theta == 0:
        return (alpha, Fraction(0), Fraction(0))
    return tuple(_frac_from(v) for v in _matrix_rpy(R))
