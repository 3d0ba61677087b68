"""Robots from URDF: a robot description file (YAML) + its URDF -> a :class:`RobotSpec`.

The description (format: docs/robots.md) names the URDF, the base (``fixed``: the URDF's
root link is the world; ``planar``: the root link moves in the x-z plane along the named
free coordinates, a subset of x, z, pitch), the actuated joints, the contact points (a link
and a point in that link's frame), display hints, the default scenario and the study
defaults. :func:`load_description` checks it all and builds the model:

* A planar base is made by injecting virtual joints world -> x (prismatic along +x) -> z
  (prismatic along +z) -> pitch (revolute about -y) -> root link into the URDF before
  adam-robotics reads it, so adam's fixed-base dynamics (base transform = identity, base
  velocity = 0) *are* the planar model: ``M(q)`` is the joint block of adam's CRBA mass
  matrix and ``C(q, v)`` the joint rows of its RNEA bias force (Coriolis, centrifugal and
  gravity, g = 9.81 as the hand-derived models).
* Contact positions come from adam's forward kinematics of the contact's link,
  ``p = H_link(q) [point; 1]``; ``J_N = dz/dq`` and ``J_T = dx/dq`` are CasADi's exact
  derivatives of them, as in :func:`erm_planner.robots.base.build_model`.
* Every moving joint must keep the motion in the plane: in the root frame, revolute axes
  along +-y, prismatic axes in x-z (the checks name the joint and the fix). Joints out of
  the plane (a 3D robot's abduction) can be locked at an angle (``locked:``).
* The URDF adam reads is written from the user's (:func:`_adam_urdf`): the spec's
  defaults filled in where adam-robotics 0.5.0 fails without them, visual and collision
  geometry dropped unread (meshes and ``package://`` URIs are never opened), locked joints
  made fixed.
* URDF effort limits become the scenario's control limits (when the scenario gives none),
  position limits the configuration bounds; both can be overridden in the description.

Angles are counterclockwise in the x-z plane seen with x to the right and z up (a rotation
about -y), as the built-in robots' angles: a URDF joint about ``0 -1 0`` measures them so.
"""

from __future__ import annotations

import copy
import hashlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import casadi as ca
import numpy as np
import yaml

from .base import GRAVITY, RobotModel, model_from_expressions
from .spec import ClearanceFigure, Display, RobotSpec, StudyDefaults

BASE_COORDINATES = ("x", "z", "pitch")
VIRTUAL_PREFIX = "erm_base_"          # names of the injected links and joints
WORLD_LINK = VIRTUAL_PREFIX + "world"
_AXIS_TOLERANCE = 1e-9
_DESCRIPTION_KEYS = ("name", "urdf", "plane", "base", "actuated", "contacts", "joint_bounds",
                     "locked", "display", "scenario", "study", "description")
# URDF elements of a link that the dynamics use: everything else (visual and collision
# geometry, meshes and their package:// URIs, simulator tags) is dropped unread
_LINK_KEEPS = ("inertial",)
# the parts of a joint adam reads; the rest (dynamics, calibration, safety_controller,
# simulator tags) does not change the rigid-body model
_JOINT_KEEPS = ("parent", "child", "origin", "axis", "limit")


class DescriptionError(ValueError):
    """A robot description (or its URDF) that cannot be used; the message names the item."""


@dataclass(frozen=True)
class Contact:
    name: str
    link: str
    point: tuple[float, float, float]


@dataclass(frozen=True)
class Actuator:
    joint: str
    control: str
    effort: float           # |u| limit; inf = none


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str               # revolute | continuous | prismatic | fixed
    parent: str
    child: str
    lower: float
    upper: float
    effort: float
    xyz: np.ndarray         # <origin xyz>, the spec's default 0 0 0 when left out
    rotation: np.ndarray    # <origin rpy> as a matrix, R = Rz(yaw) Ry(pitch) Rx(roll)
    axis: np.ndarray        # the unit <axis> in the joint frame (default 1 0 0)
    mimic: bool


def rpy_matrix(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """The rotation of a URDF ``rpy`` (fixed axes x, y, z: ``Rz(yaw) Ry(pitch) Rx(roll)``)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """The URDF ``rpy`` of a rotation matrix (the inverse of :func:`rpy_matrix`; at
    pitch = +-pi/2 the yaw is taken as 0)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:
        return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _keeps_the_plane(R: np.ndarray) -> bool:
    """Whether a frame rotation keeps the x-z plane: it maps y to +y or -y (a rotation
    about y, possibly composed with a flip of y), so every later joint stays planar."""
    return abs(abs(R[1, 1]) - 1.0) <= _AXIS_TOLERANCE


def _fail(where: str, text: str) -> NoReturn:
    raise DescriptionError(f"robot description {where}: {text}")


def _number_list(value, length: int, where: str, item: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        _fail(where, f"{item}: expected a list of {length} numbers, got {value!r}")
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        _fail(where, f"{item}: expected a list of {length} numbers, got {value!r}")
    if not all(math.isfinite(v) for v in out):
        _fail(where, f"{item}: expected finite numbers, got {value!r}")
    return out


def _bound(value, where: str, item: str, default: float) -> float:
    if value is None:
        return default
    try:
        out = float(value)
    except (TypeError, ValueError):
        _fail(where, f"{item}: expected a number or null, got {value!r}")
    if math.isnan(out):
        _fail(where, f"{item}: expected a number or null, got {value!r}")
    return out


def _triple(text: str | None, where: str, item: str) -> np.ndarray:
    if text is None:
        return np.zeros(3)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) != 3:
        _fail(where, f"{item}: expected three numbers, got {text!r}")
    return np.array(values)


def _read_urdf(path: Path, where: str) -> ET.Element:
    try:
        text = path.read_text()
    except FileNotFoundError:
        _fail(where, f"urdf: no file {str(path)!r}")
    except OSError as exc:
        _fail(where, f"urdf: cannot read {str(path)!r}: {exc.strerror or exc}")
    except UnicodeDecodeError:
        _fail(where, f"urdf: {str(path)!r} is not a text file")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        _fail(where, f"urdf: {str(path)!r} is not well-formed XML: {exc}")
    if root.tag != "robot":
        _fail(where, f"urdf: {str(path)!r}: the root element is <{root.tag}>, not <robot>")
    return root


def _parse_joints(root: ET.Element, links: set[str], where: str) -> list[_Joint]:
    """The URDF's joints, as the spec reads them: a missing <origin> (or its xyz / rpy)
    is the identity, a missing <axis> is 1 0 0; no plane checks here (they depend on
    which joints the description locks: :func:`_check_plane`)."""
    joints = []
    for element in root.findall("joint"):
        name = element.get("name")
        if not name:
            _fail(where, "urdf: a <joint> without a name")
        kind = element.get("type", "")
        at = f"urdf: joint {name!r}"
        if kind in ("floating", "planar"):
            _fail(where, f"{at}: type {kind!r} is not supported; give the base as "
                         f"'base: {{type: planar, ...}}' in the description instead")
        if kind not in ("revolute", "continuous", "prismatic", "fixed"):
            _fail(where, f"{at}: unknown joint type {kind!r}; expected revolute, "
                         f"continuous, prismatic or fixed")
        parent = element.find("parent")
        child = element.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            _fail(where, f"{at}: needs <parent link=...> and <child link=...>")
        for end, link in (("parent", parent.get("link")), ("child", child.get("link"))):
            if link not in links:
                _fail(where, f"{at}: its {end} link {link!r} is not a link of the URDF")
        origin = element.find("origin")
        xyz = _triple(origin.get("xyz") if origin is not None else None, where, f"{at}: xyz")
        rpy = _triple(origin.get("rpy") if origin is not None else None, where, f"{at}: rpy")
        axis = np.array([1.0, 0.0, 0.0])
        if kind != "fixed":
            axis_el = element.find("axis")
            if axis_el is not None and axis_el.get("xyz") is not None:
                axis = _triple(axis_el.get("xyz"), where, f"{at}: axis")
            norm = float(np.linalg.norm(axis))
            if norm == 0.0:
                _fail(where, f"{at}: axis is zero")
            axis = axis / norm
        limit = element.find("limit")
        lower, upper, effort = -math.inf, math.inf, math.inf
        if limit is not None:
            lo = _bound(limit.get("lower"), where, f"{at}: limit lower", 0.0)
            hi = _bound(limit.get("upper"), where, f"{at}: limit upper", 0.0)
            if kind != "continuous" and lo < hi:
                lower, upper = lo, hi
            elif kind != "continuous" and lo > hi:
                _fail(where, f"{at}: limit lower {lo} > upper {hi}")
            eff = _bound(limit.get("effort"), where, f"{at}: limit effort", math.inf)
            effort = eff if eff > 0 else math.inf
        joints.append(_Joint(name, kind, parent.get("link") or "", child.get("link") or "",
                             lower, upper, effort, xyz, rpy_matrix(rpy), axis,
                             element.find("mimic") is not None))
    return joints


def _locked(value, joint_of: dict[str, _Joint], where: str) -> dict[str, float]:
    """The description's ``locked: {joint: angle}`` (m for a prismatic joint), checked."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        _fail(where, f"locked: expected a mapping joint: angle (rad), got {value!r}")
    out = {}
    for joint, angle in value.items():
        at = f"locked: {joint}"
        if joint not in joint_of:
            _fail(where, f"{at}: not a joint of the URDF (joints: {sorted(joint_of)})")
        j = joint_of[joint]
        if j.kind == "fixed":
            _fail(where, f"{at}: the joint is fixed already; leave it out")
        a = _bound(angle, where, at, math.nan)
        if not math.isfinite(a):
            _fail(where, f"{at}: expected a finite angle (rad, m for a prismatic joint), "
                         f"got {angle!r}")
        if not j.lower <= a <= j.upper:
            _fail(where, f"{at}: {a} is outside the joint's URDF limits "
                         f"[{j.lower}, {j.upper}]; lock it within them")
        out[str(joint)] = a
    return out


def _locked_origin(joint: _Joint, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """(xyz, R) of the fixed joint that ``joint`` locked at ``angle`` is: its origin
    followed by its own motion at that angle (a rotation about its axis, or a shift
    along it)."""
    if joint.kind == "prismatic":
        return joint.xyz + joint.rotation @ (joint.axis * angle), joint.rotation
    return joint.xyz, joint.rotation @ axis_rotation(joint.axis, angle)


def _check_plane(joints: Sequence[_Joint], locked: dict[str, float], root: str,
                 where: str) -> None:
    """Every moving joint keeps the motion in the x-z plane: its axis in the root frame
    (through the origins of the joints above it, a locked joint's with its lock folded in)
    is along +-y for a revolute joint and in x-z for a prismatic one. Then it stays so in
    every configuration (motions about y keep y). Rigid parts may be turned any way (a
    sensor frame, a fixed link out of the plane). The error names the joint, its child
    link, what turned it out of the plane and the fix."""
    below: dict[str, list[_Joint]] = {}
    for j in joints:
        below.setdefault(j.parent, []).append(j)
    # (link, its frame's rotation at q = 0, the joint above it that turned y away from +-y)
    stack: list[tuple[str, np.ndarray, _Joint | None]] = [(root, np.eye(3), None)]
    while stack:
        link, R_parent, turned_by = stack.pop()
        for j in below.get(link, []):
            lock = locked.get(j.name)
            R = R_parent @ (j.rotation if lock is None else _locked_origin(j, lock)[1])
            culprit = None if _keeps_the_plane(R) else (turned_by or j)
            stack.append((j.child, R, culprit))
            if lock is not None or j.kind == "fixed":
                continue
            at = f"urdf: joint {j.name!r} (child link {j.child!r})"
            if j.mimic:
                _fail(where, f"{at}: mimic joints are not supported; lock it "
                             f"('locked: {{{j.name}: 0.0}}' in the description)")
            axis = R @ j.axis
            if j.kind == "prismatic":
                planar = abs(axis[1]) <= _AXIS_TOLERANCE
                wanted = "a prismatic axis must lie in x-z"
            else:
                planar = abs(axis[0]) <= _AXIS_TOLERANCE and abs(axis[2]) <= _AXIS_TOLERANCE
                wanted = "a revolute axis must be along +-y"
            if planar:
                continue
            got = f"got {np.round(axis, 9).tolist()} in the root frame"
            if culprit is j:
                _fail(where, f"{at}: is not in the x-z plane: {wanted}, {got}: its <origin "
                             f"rpy> turns y away from +-y; only rotations about y (and "
                             f"flips of y) keep the plane")
            if culprit is not None:
                how = (f"locked at {locked[culprit.name]}" if culprit.name in locked
                       else "its <origin rpy>")
                _fail(where, f"{at}: is not in the x-z plane: {wanted}, {got}: joint "
                             f"{culprit.name!r} ({how}) turns the links after it out of "
                             f"the plane; lock it at 0 (or at an angle that keeps y along "
                             f"+-y)")
            _fail(where, f"{at}: is not in the x-z plane: {wanted}, {got}; a joint out "
                         f"of the plane (abduction, yaw) can be locked: "
                         f"'locked: {{{j.name}: 0.0}}' in the description")


def _tree_keypoints(link_names: Sequence[str], joints: Sequence[_Joint],
                    contacts: Sequence[Contact], root: str, with_root: bool) -> list[str]:
    """The default drawing: every link's frame origin (and its contact points) in one
    polyline that walks the tree depth first, down each branch and back up to where the
    next one starts (so a quadruped's four legs hang from its body); ``with_root``: the
    root link is drawn (a planar base), else the polyline starts below it."""
    children: dict[str, list[str]] = {n: [] for n in link_names}
    for j in joints:
        children[j.parent].append(j.child)
    out: list[str] = []

    def walk(link: str):
        out.append(link)
        for contact in contacts:
            if contact.link == link:
                out.extend([contact.name, link])
        for child in children[link]:
            walk(child)
            out.append(link)

    walk(root)
    while len(out) > 1 and out[-1] in out[:-1]:
        out.pop()          # the way back up after the last branch draws nothing new
    if not with_root and len(out) > 1 and root not in out[1:]:
        out = out[1:]
    return out


def _massless(link: ET.Element):
    """Give ``link`` a zero <inertial> (adam-robotics 0.5.0 fails on links without one)."""
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
    ET.SubElement(inertial, "mass", {"value": "0"})
    ET.SubElement(inertial, "inertia", {k: "0" for k in ("ixx", "ixy", "ixz", "iyy", "iyz",
                                                          "izz")})


def _number_text(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _adam_urdf(root: ET.Element, base_link: str, coordinates: Sequence[str],
               joints: Sequence[_Joint], locked: dict[str, float]) -> str:
    """The URDF adam reads, written so that adam-robotics 0.5.0 reads it as the URDF spec
    does (it fails on a joint without <origin>, on a missing <axis>, on a link without
    <inertial>, and scales a rotation by a non-unit axis):

    * only <link> and <joint> elements; a link keeps its <inertial> alone (visual and
      collision geometry, meshes, ``package://`` URIs, simulator tags are dropped
      unread), with the spec's defaults written out (origin identity, mass and inertia 0);
    * every joint gets an explicit <origin xyz rpy> (identity when left out) and a moving
      one a unit <axis> (1 0 0 when left out); values the URDF gives are kept as written;
    * a locked joint becomes a fixed joint whose origin is its own followed by its motion
      at the lock angle (:func:`_locked_origin`);
    * a planar base: the virtual joints world -> x -> z -> pitch -> base link
      (``coordinates`` of them).
    """
    adam = ET.Element("robot", {"name": root.get("name", "robot")})
    by_name = {j.name: j for j in joints}
    for element in root:
        if element.tag == "link":
            _adam_link(adam, element)
        elif element.tag == "joint":
            _adam_joint(adam, element, by_name[element.get("name", "")], locked)
    if coordinates:
        _adam_planar_base(adam, base_link, coordinates)
    return ET.tostring(adam, encoding="unicode")


def _adam_link(adam: ET.Element, element: ET.Element) -> None:
    """Append the link ``element`` to ``adam`` with its <inertial> alone, the spec's
    defaults written out."""
    link = ET.SubElement(adam, "link", {"name": element.get("name", "")})
    for keep in _LINK_KEEPS:
        for child in element.findall(keep):
            link.append(copy.deepcopy(child))
    inertial = link.find("inertial")
    if inertial is None:
        _massless(link)
        return
    origin = inertial.find("origin")
    if origin is None:        # the URDF default, which adam needs
        origin = ET.Element("origin")
        inertial.insert(0, origin)
    origin.set("xyz", origin.get("xyz", "0 0 0"))
    origin.set("rpy", origin.get("rpy", "0 0 0"))
    if inertial.find("mass") is None:
        ET.SubElement(inertial, "mass", {"value": "0"})
    inertia = inertial.find("inertia")
    if inertia is None:
        inertia = ET.SubElement(inertial, "inertia")
    for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        inertia.set(k, inertia.get(k, "0"))


def _adam_joint(adam: ET.Element, element: ET.Element, j: _Joint,
                locked: dict[str, float]) -> None:
    """Append the joint ``element`` (parsed as ``j``) to ``adam``: an explicit origin, a
    unit axis, a locked joint made fixed at its lock angle."""
    kind = "fixed" if j.name in locked else j.kind
    joint = ET.SubElement(adam, "joint", {"name": j.name, "type": kind})
    for keep in _JOINT_KEEPS:
        for child in element.findall(keep):
            joint.append(copy.deepcopy(child))
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", origin.get("xyz", "0 0 0"))
    origin.set("rpy", origin.get("rpy", "0 0 0"))
    axis = joint.find("axis")
    if j.name in locked:
        xyz, R = _locked_origin(j, locked[j.name])
        origin.set("xyz", _number_text(xyz))
        origin.set("rpy", _number_text(matrix_rpy(R)))
        for gone in joint.findall("axis") + joint.findall("limit"):
            joint.remove(gone)
    elif kind != "fixed":
        if axis is None:
            axis = ET.SubElement(joint, "axis")
        given = axis.get("xyz")
        if given is None or abs(float(np.linalg.norm(_triple(given, "", ""))) - 1.0) \
                > 1e-12:
            axis.set("xyz", _number_text(j.axis))
        limit = joint.find("limit")
        if limit is not None:     # urdf_parser_py needs effort and velocity
            for k in ("effort", "velocity"):
                limit.set(k, limit.get(k, "0"))


def _adam_planar_base(adam: ET.Element, base_link: str, coordinates: Sequence[str]) -> None:
    """Insert the virtual links and joints world -> x -> z -> pitch -> ``base_link``
    (``coordinates`` of them) into ``adam``."""
    chain = [WORLD_LINK] + [f"{VIRTUAL_PREFIX}{c}_link" for c in coordinates[:-1]] + [base_link]
    axes = {"x": ("prismatic", "1 0 0"), "z": ("prismatic", "0 0 1"),
            "pitch": ("continuous", "0 -1 0")}
    for virtual in chain[:-1]:
        element = ET.Element("link", {"name": virtual})
        _massless(element)
        adam.insert(0, element)
    for i, coordinate in enumerate(coordinates):
        kind, axis_text = axes[coordinate]
        joint = ET.SubElement(adam, "joint", {"name": VIRTUAL_PREFIX + coordinate,
                                              "type": kind})
        ET.SubElement(joint, "parent", {"link": chain[i]})
        ET.SubElement(joint, "child", {"link": chain[i + 1]})
        ET.SubElement(joint, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
        ET.SubElement(joint, "axis", {"xyz": axis_text})
        ET.SubElement(joint, "limit", {"lower": "0", "upper": "0", "effort": "0",
                                       "velocity": "0"})


def _study(data, where: str) -> StudyDefaults:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        _fail(where, f"study: expected a mapping, got {data!r}")
    known = ("sigma_field", "sigma_label", "frictions", "height_offsets",
             "erm_scenario_fields", "clearance")
    unknown = sorted(set(data) - set(known))
    if unknown:
        _fail(where, f"study: unknown keys {unknown}; expected some of {list(known)}")
    sigma_field = data.get("sigma_field", "height_sigma")
    if sigma_field not in ("friction_sigma", "height_sigma"):
        _fail(where, f"study: sigma_field: expected friction_sigma or height_sigma, "
                     f"got {sigma_field!r}")
    frictions = data.get("frictions")
    offsets = data.get("height_offsets")
    if frictions is None and offsets is None:
        if sigma_field == "friction_sigma":
            frictions = np.linspace(0.3, 0.7, 10).tolist()
        else:
            offsets = np.linspace(-0.05, 0.05, 5).tolist()
    clearance = data.get("clearance")
    if clearance is not None:
        if not isinstance(clearance, dict) or set(clearance) - {"file", "ylabel"}:
            _fail(where, "study: clearance: expected {file: NAME.png, ylabel: TEXT}")
        clearance = ClearanceFigure(str(clearance.get("file", "clearance.png")),
                                    str(clearance.get("ylabel", "contact distance (m)")))
    return StudyDefaults(
        sigma_field=sigma_field,
        sigma_label=str(data.get("sigma_label", sigma_field)),
        frictions=None if frictions is None else
        _number_list(frictions, len(frictions), where, "study: frictions"),
        height_offsets=None if offsets is None else
        _number_list(offsets, len(offsets), where, "study: height_offsets"),
        erm_scenario_fields=tuple(str(f) for f in data.get("erm_scenario_fields") or ()),
        clearance=clearance)


def _scenario(value, directory: Path, name: str, where: str) -> tuple[str, dict]:
    """(source, mapping) of the robot's default scenario; its ``model`` key is ``name``."""
    if isinstance(value, str):
        path = (directory / value).resolve()
        try:
            with open(path) as f:
                data = yaml.safe_load(f)
        except FileNotFoundError:
            _fail(where, f"scenario: no file {str(path)!r}")
        except (OSError, yaml.YAMLError) as exc:
            _fail(where, f"scenario: cannot read {str(path)!r}: {exc}")
        source = str(path)
    elif isinstance(value, dict):
        data, source = copy.deepcopy(value), where
        if data.get("model", name) != name:
            _fail(where, f"scenario: model: {data['model']!r} is not this robot ({name!r}); "
                         f"leave it out")
    else:
        _fail(where, f"scenario: expected a mapping (inline scenario) or a file path, "
                     f"got {value!r}")
    if not isinstance(data, dict):
        _fail(where, f"scenario: {source} does not hold a mapping")
    data["model"] = name      # a scenario file shared with another robot serves this one
    return source, data


def _read_description(path: Path, where: str) -> tuple[bytes, dict]:
    """The description file's bytes and its mapping, its keys checked."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        _fail(where, "no such file")
    except OSError as exc:
        _fail(where, f"cannot read it: {exc.strerror or exc}")
    try:
        data = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        _fail(where, f"is not valid YAML: {exc}")
    if not isinstance(data, dict):
        _fail(where, "does not hold a mapping")
    unknown = sorted(set(data) - set(_DESCRIPTION_KEYS))
    if unknown:
        _fail(where, f"unknown keys {unknown}; expected some of {list(_DESCRIPTION_KEYS)}")
    missing = [k for k in ("name", "urdf", "base", "contacts", "scenario") if k not in data]
    if missing:
        _fail(where, f"missing keys {missing}")
    name = data["name"]
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
        _fail(where, f"name: expected letters, digits, '_' or '-', got {name!r}")
    if data.get("plane", "x-z") != "x-z":
        _fail(where, f"plane: only 'x-z' is supported, got {data.get('plane')!r}")
    if not isinstance(data["urdf"], str):
        _fail(where, f"urdf: expected a file path, got {data['urdf']!r}")
    return raw, data


@dataclass(frozen=True)
class _Tree:
    """The URDF's kinematic tree, checked: one root, planar joints, reserved names unused."""
    link_names: list[str]           # in document order
    joints: list[_Joint]            # in document order
    locked: dict[str, float]        # joint name -> lock angle
    root_link: str

    @property
    def links(self) -> set[str]:
        return set(self.link_names)

    @property
    def joint_of(self) -> dict[str, _Joint]:
        return {j.name: j for j in self.joints}


def _tree(root: ET.Element, locked_data, where: str) -> _Tree:
    link_names = [el.get("name") or "" for el in root.findall("link")]
    if "" in link_names:
        _fail(where, "urdf: a <link> without a name")
    duplicates = sorted({n for n in link_names if link_names.count(n) > 1})
    if duplicates:
        _fail(where, f"urdf: links named twice: {duplicates}")
    joints = _parse_joints(root, set(link_names), where)
    joint_names = [j.name for j in joints]
    twice = sorted({n for n in joint_names if joint_names.count(n) > 1})
    if twice:
        _fail(where, f"urdf: joints named twice: {twice}")
    locked = _locked(locked_data, {j.name: j for j in joints}, where)
    children = [j.child for j in joints]
    adopted = sorted({n for n in children if children.count(n) > 1})
    if adopted:
        _fail(where, f"urdf: links that are the child of two joints: {adopted}; a URDF "
                     f"is a tree")
    roots = [n for n in link_names if n not in children]
    if len(roots) != 1:
        _fail(where, f"urdf: expected one root link (a link that is no joint's child), "
                     f"got {roots}")
    _check_plane(joints, locked, roots[0], where)
    for name_ in link_names + joint_names:
        if name_.startswith(VIRTUAL_PREFIX):
            _fail(where, f"urdf: {name_!r}: names starting with {VIRTUAL_PREFIX!r} are "
                         f"reserved for the planar base")
    return _Tree(link_names, joints, locked, roots[0])


def _base(base, tree: _Tree, where: str) -> tuple[str, tuple[str, ...], dict[str, str]]:
    """(base link, its free coordinates among x / z / pitch, coordinate -> its name)."""
    links = tree.links
    if not isinstance(base, dict) or base.get("type") not in ("fixed", "planar"):
        _fail(where, f"base: expected {{type: fixed}} or {{type: planar, link: ..., "
                     f"coordinates: [...]}}, got {base!r}")
    extra = sorted(set(base) - {"type", "link", "coordinates", "names"})
    if extra:
        _fail(where, f"base: unknown keys {extra}")
    base_coordinates: tuple[str, ...] = ()
    base_link = base.get("link", tree.root_link)
    if base_link not in links:
        _fail(where, f"base: link {base_link!r} is not a link of the URDF "
                     f"(links: {sorted(links)})")
    if base_link != tree.root_link:
        _fail(where, f"base: link {base_link!r} is not the URDF's root link "
                     f"{tree.root_link!r}")
    if base["type"] == "planar":
        coords = base.get("coordinates", list(BASE_COORDINATES))
        if (not isinstance(coords, list) or not coords
                or any(c not in BASE_COORDINATES for c in coords)
                or len(set(coords)) != len(coords)):
            _fail(where, f"base: coordinates: expected a non-empty subset of "
                         f"{list(BASE_COORDINATES)}, got {coords!r}")
        base_coordinates = tuple(c for c in BASE_COORDINATES if c in coords)
    elif "coordinates" in base or "names" in base:
        _fail(where, "base: a fixed base has no coordinates")
    names = base.get("names", list(base_coordinates))
    if not isinstance(names, list) or len(names) != len(base_coordinates) \
            or not all(isinstance(n, str) and n for n in names):
        _fail(where, f"base: names: expected {len(base_coordinates)} names for "
                     f"{list(base_coordinates)}, got {names!r}")
    return base_link, base_coordinates, dict(zip(base_coordinates, names))


def _joint_bounds(overrides, tree: _Tree, moving: Sequence[_Joint], n_base: int,
                  coordinate_names: tuple[str, ...], index: dict[str, int],
                  where: str) -> tuple[np.ndarray, np.ndarray]:
    """(q_lower, q_upper): the URDF's position limits, overridden by ``joint_bounds``."""
    nq = len(coordinate_names)
    q_lower = np.full(nq, -np.inf)
    q_upper = np.full(nq, np.inf)
    for i, j in enumerate(moving, start=n_base):
        q_lower[i], q_upper[i] = j.lower, j.upper
    overrides = overrides or {}
    if not isinstance(overrides, dict):
        _fail(where, f"joint_bounds: expected a mapping coordinate: [lower, upper], "
                     f"got {overrides!r}")
    locked = tree.locked
    for coordinate, pair in overrides.items():
        if coordinate in locked:
            _fail(where, f"joint_bounds: {coordinate!r} is locked (locked: "
                         f"{{{coordinate}: {locked[coordinate]}}}); bound it or lock it, "
                         f"not both")
        if coordinate not in index:
            _fail(where, f"joint_bounds: {coordinate!r} is not a coordinate "
                         f"({list(coordinate_names)})")
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            _fail(where, f"joint_bounds: {coordinate}: expected [lower, upper] (null: none)")
        lo = _bound(pair[0], where, f"joint_bounds: {coordinate}: lower", -math.inf)
        hi = _bound(pair[1], where, f"joint_bounds: {coordinate}: upper", math.inf)
        if lo > hi:
            _fail(where, f"joint_bounds: {coordinate}: lower {lo} > upper {hi}")
        q_lower[index[coordinate]], q_upper[index[coordinate]] = lo, hi
    return q_lower, q_upper


def _actuator(k: int, item, tree: _Tree, coordinate_names: tuple[str, ...],
              index: dict[str, int], where: str) -> Actuator:
    at = f"actuated[{k}]"
    if isinstance(item, str):
        item = {"joint": item}
    if not isinstance(item, dict) or "joint" not in item \
            or set(item) - {"joint", "control", "effort"}:
        _fail(where, f"{at}: expected a joint name or {{joint, control, effort}}, "
                     f"got {item!r}")
    joint = item["joint"]
    locked, joint_of = tree.locked, tree.joint_of
    if joint in locked:
        _fail(where, f"{at}: joint {joint!r} is locked (locked: {{{joint}: "
                     f"{locked[joint]}}}); a locked joint cannot be actuated: unlock "
                     f"it or leave it out of actuated")
    if joint in joint_of and joint_of[joint].kind == "fixed":
        _fail(where, f"{at}: joint {joint!r} is fixed; it cannot be actuated")
    if joint not in index:
        _fail(where, f"{at}: joint {joint!r} is not a moving joint of the URDF or a "
                     f"base coordinate (coordinates: {list(coordinate_names)})")
    default_effort = joint_of[joint].effort if joint in joint_of else math.inf
    effort = _bound(item.get("effort"), where, f"{at}: effort", default_effort)
    if not effort > 0:
        _fail(where, f"{at}: effort: must be > 0, got {effort}")
    return Actuator(joint, str(item.get("control", f"tau_{joint}")), effort)


def _actuators(actuated, tree: _Tree, coordinate_names: tuple[str, ...],
               index: dict[str, int], where: str) -> list[Actuator]:
    actuated = actuated or []
    if not isinstance(actuated, list):
        _fail(where, f"actuated: expected a list of joints, got {actuated!r}")
    actuators = [_actuator(k, item, tree, coordinate_names, index, where)
                 for k, item in enumerate(actuated)]
    controls = [a.control for a in actuators]
    if len(set(controls)) != len(controls):
        _fail(where, f"actuated: controls named twice: {controls}")
    if len({a.joint for a in actuators}) != len(actuators):
        _fail(where, "actuated: a joint is listed twice")
    return actuators


def _contacts(contacts_data, links: set[str], where: str) -> list[Contact]:
    if not isinstance(contacts_data, list) or not contacts_data:
        _fail(where, f"contacts: expected a non-empty list, got {contacts_data!r}")
    contacts = []
    for k, item in enumerate(contacts_data):
        at = f"contacts[{k}]"
        if not isinstance(item, dict) or set(item) - {"name", "link", "point"} \
                or "link" not in item:
            _fail(where, f"{at}: expected {{name, link, point: [x, y, z]}}, got {item!r}")
        cname = str(item.get("name", f"contact{k}"))
        at = f"{at} ({cname})"
        if item["link"] not in links:
            _fail(where, f"{at}: link {item['link']!r} is not a link of the URDF "
                         f"(links: {sorted(links)})")
        x, y, z = _number_list(item.get("point", [0, 0, 0]), 3, where, f"{at}: point")
        contacts.append(Contact(cname, item["link"], (x, y, z)))
    if len({c.name for c in contacts}) != len(contacts):
        _fail(where, f"contacts: names used twice: {[c.name for c in contacts]}")
    return contacts


def _display(display, tree: _Tree, contacts: Sequence[Contact], planar: bool,
             where: str) -> tuple[str, tuple[float, float, float], list]:
    """(shape, scale, keypoint names) of the display hints."""
    display = display or {}
    if not isinstance(display, dict) or set(display) - {"shape", "scale", "keypoints"}:
        _fail(where, f"display: expected {{shape, scale, keypoints}}, got {display!r}")
    shape = display.get("shape", "sphere")
    if shape not in ("sphere", "cube"):
        _fail(where, f"display: shape: expected sphere or cube, got {shape!r}")
    sx, sy, sz = _number_list(display.get("scale", [0.3, 0.3, 0.3]), 3, where,
                              "display: scale")
    contact_of = {c.name: c for c in contacts}
    keypoint_names = display.get("keypoints") or _tree_keypoints(
        tree.link_names, tree.joints, contacts, tree.root_link, with_root=planar)
    if not isinstance(keypoint_names, list):
        _fail(where, f"display: keypoints: expected a list of link or contact names, "
                     f"got {keypoint_names!r}")
    links = tree.links
    for kp in keypoint_names:
        if kp not in links and kp not in contact_of:
            _fail(where, f"display: keypoints: {kp!r} is neither a link nor a contact")
    return shape, (sx, sy, sz), keypoint_names


def load_description(path: str | Path) -> RobotSpec:
    """Read, check and build the robot description at ``path`` (not registered).

    Raises :class:`DescriptionError` (a ValueError) naming the item that is wrong.
    """
    path = Path(path).expanduser().resolve()
    where = repr(str(path))
    raw, data = _read_description(path, where)
    name = data["name"]
    urdf_path = (path.parent / data["urdf"]).resolve()
    root = _read_urdf(urdf_path, where)
    tree = _tree(root, data.get("locked"), where)
    locked = tree.locked
    base_link, base_coordinates, base_names = _base(data["base"], tree, where)

    # --- coordinates: the base's, then the URDF's moving joints in document order
    moving = [j for j in tree.joints if j.kind != "fixed" and j.name not in locked]
    coordinate_names = (tuple(base_names[c] for c in base_coordinates)
                        + tuple(j.name for j in moving))
    if len(set(coordinate_names)) != len(coordinate_names):
        _fail(where, f"coordinates named twice: {list(coordinate_names)}")
    adam_joints = [VIRTUAL_PREFIX + c for c in base_coordinates] + [j.name for j in moving]
    nq = len(coordinate_names)
    if nq == 0:
        _fail(where, "the robot has no coordinates (a fixed base and no moving joints)")
    # a coordinate by its name, or a base coordinate by x / z / pitch too
    index = {**{c: coordinate_names.index(base_names[c]) for c in base_coordinates},
             **{n: i for i, n in enumerate(coordinate_names)}}
    q_lower, q_upper = _joint_bounds(data.get("joint_bounds"), tree, moving,
                                     len(base_coordinates), coordinate_names, index, where)
    actuators = _actuators(data.get("actuated"), tree, coordinate_names, index, where)
    controls = [a.control for a in actuators]
    B = np.zeros((nq, len(actuators)))
    for k, a in enumerate(actuators):
        B[index[a.joint], k] = 1.0
    contacts = _contacts(data["contacts"], tree.links, where)
    shape, scale, keypoint_names = _display(data.get("display"), tree, contacts,
                                            data["base"]["type"] == "planar", where)

    urdf_text = _adam_urdf(root, base_link, base_coordinates, tree.joints, locked)
    identity = hashlib.sha256(raw + b"\0" + urdf_text.encode()).hexdigest()[:16]
    scenario_source, scenario_data = _scenario(data["scenario"], path.parent, name, where)

    def factory(**parameters) -> RobotModel:
        if parameters:
            raise ValueError(f"model {name}: a robot from URDF takes no parameters, "
                             f"got {sorted(parameters)}")
        return _build_model(name, urdf_text, adam_joints, coordinate_names, controls, B,
                            contacts, keypoint_names, q_lower, q_upper, identity, where,
                            str(data.get("description", f"{name} (from {urdf_path.name})")))

    model = factory()       # build once now: adam errors surface at load time
    efforts = [a.effort for a in actuators]
    if "control_limits" not in scenario_data and all(math.isfinite(e) for e in efforts):
        scenario_data["control_limits"] = efforts
    spec = RobotSpec(
        name=name, factory=lambda **p: model if not p else factory(**p),
        scenario=scenario_source, study=_study(data.get("study"), where),
        display=Display(shape=shape, scale=lambda parameters: scale),
        description=model.description, source=str(path), scenario_data=scenario_data,
        identity=model.identity)
    return spec


def _adam():
    """adam-robotics' CasADi KinDynComputations, with its prismatic joints fixed.

    adam-robotics 0.5.0 builds a prismatic joint's motion subspace from three 3-vectors
    of zeros (12 rows instead of 6: ``StdJoint.motion_subspace``), so every model with a
    prismatic joint, a planar base included, fails in its CRBA with "incompatible
    dimensions". The patch gives it the 6-row ``[axis; 0 0 0]`` it is documented to be
    (and that revolute joints get), only when adam's own answer has the wrong size; the
    tests check the resulting models against the hand-derived ones to 1e-9.
    """
    from adam.casadi import KinDynComputations
    from adam.model.std_factories.std_joint import StdJoint

    if not getattr(StdJoint, "_erm_prismatic_patch", False):
        original = StdJoint.motion_subspace

        def motion_subspace(self):
            out = original(self)
            if self.type == "prismatic" and out.shape[0] != 6:
                z = self.math.zeros(1)
                out = self.math.vertcat(self.axis[0], self.axis[1], self.axis[2], z, z, z)
            return out

        StdJoint.motion_subspace = motion_subspace
        StdJoint._erm_prismatic_patch = True
    return KinDynComputations


def _build_model(name: str, urdf_text: str, adam_joints: list[str],
                 coordinate_names: tuple[str, ...], controls: Sequence[str], B: np.ndarray,
                 contacts: Sequence[Contact], keypoint_names: Sequence[str],
                 q_lower: np.ndarray, q_upper: np.ndarray, identity: str, where: str,
                 description: str) -> RobotModel:
    """The RobotModel from adam's fixed-base dynamics of ``urdf_text``: M, C, the
    contact and drawing points and the energies from adam, the rest (Jacobians, the
    named Functions) from :func:`~.base.model_from_expressions`, as the built-in robots'."""
    try:
        kindyn = _adam()(urdf_text, adam_joints,
                                    gravity=np.array([0.0, 0.0, -GRAVITY, 0.0, 0.0, 0.0]))
    except Exception as exc:   # adam / urdf_parser_py raise many types
        _fail(where, f"urdf: adam-robotics cannot read it: {type(exc).__name__}: {exc}")
    nq = len(coordinate_names)
    q = ca.SX.sym("q", nq)
    v = ca.SX.sym("v", nq)
    H_base = ca.SX.eye(4)
    zero6 = ca.SX.zeros(6)
    M = kindyn.mass_matrix_fun()(H_base, q)[6:, 6:]
    C = kindyn.bias_force_fun()(H_base, q, zero6, v)[6:]

    frames: dict[str, Any] = {}

    def frame(link: str):
        if link not in frames:
            frames[link] = kindyn.forward_kinematics_fun(link)(H_base, q)
        return frames[link]

    def point(link: str, offset: Sequence[float]):
        H = frame(link)
        p = H[:3, :3] @ ca.DM(list(offset)) + H[:3, 3]
        return ca.vertcat(p[0], p[2])

    contact_of = {c.name: c for c in contacts}
    P: Any = ca.horzcat(*[point(c.link, c.point) for c in contacts])     # 2 x nc
    K = ca.horzcat(*[point(contact_of[k].link, contact_of[k].point) if k in contact_of
                     else point(k, (0.0, 0.0, 0.0)) for k in keypoint_names])
    body_names, body = _body_points(urdf_text, point, q, contacts)
    total_mass = float(kindyn.get_total_mass())
    T = 0.5 * v.T @ M @ v
    V = total_mass * GRAVITY * kindyn.CoM_position_fun()(H_base, q)[2]
    return model_from_expressions(
        name, q, v, M=M, C=C, P=P, K=K, T=T, V=V, coordinate_names=coordinate_names,
        control_names=controls, contact_names=[c.name for c in contacts], B=B,
        q_lower=q_lower, q_upper=q_upper, description=description, total_mass=total_mass,
        identity=f"{name}@{identity}", body_points=body, body_point_names=body_names)


def _body_points(urdf_text: str, point, q: ca.SX, contacts: Sequence[Contact]):
    """(names, 2 x P points or None) of :attr:`RobotModel.body_points` for a URDF: the
    frame origin of every link that moves with q (a link's frame origin is its parent's
    end, so these are the ends of the links too), but for a link origin that is one of
    the contacts (a contact at the point 0 0 0 of its link) and the injected base links."""
    root = ET.fromstring(urdf_text)
    at_origin = {c.link for c in contacts if not any(c.point)}
    # the base first: links that no URDF joint (only an injected one, or none) moves
    children = {j.find("child").get("link") for j in root.iter("joint")        # type: ignore[union-attr]
                if not j.get("name", "").startswith(VIRTUAL_PREFIX)}
    links = [link.get("name", "") for link in root.iter("link")]
    names, points = [], []
    for link_name in sorted(links, key=lambda n: n in children):
        if link_name.startswith(VIRTUAL_PREFIX) or link_name in at_origin:
            continue
        p = point(link_name, (0.0, 0.0, 0.0))
        if ca.depends_on(p, q):            # a link fixed to the world is not a body point
            names.append(link_name)
            points.append(p)
    return names, (ca.horzcat(*points) if points else None)
