"""Reading a URDF's joints and limits, and preparing it for the rigid-body backend.

The backend (adam) is given a URDF in which every movable joint that is not selected is
turned into a fixed joint at q = 0, so unselected joints (a gripper's fingers) are frozen
rather than crashing the backend. Selected joints must be revolute or continuous.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from hocbf.errors import ModelParameterError

_MOVABLE = ("revolute", "continuous", "prismatic", "floating", "planar")
_SUPPORTED = ("revolute", "continuous")


@dataclass(frozen=True)
class JointInfo:
    """One URDF joint: limits in rad, rad/s and N m (inf where the URDF gives none)."""

    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float
    velocity: float
    effort: float


def read_urdf(source: str | Path) -> tuple[str, ET.Element]:
    """The URDF text and its parsed root, from a path or a URDF string."""
    text = str(source)
    if not text.lstrip().startswith("<"):
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        text = path.read_text()
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelParameterError(f"not a readable URDF: {exc}") from exc
    if root.tag != "robot":
        raise ModelParameterError(f"a URDF's root element must be <robot>, got <{root.tag}>")
    return text, root


def _float(elem: ET.Element | None, key: str, default: float) -> float:
    value = None if elem is None else elem.get(key)
    return default if value is None else float(value)


def _link_of(joint: ET.Element, tag: str) -> str:
    elem = joint.find(tag)
    name = None if elem is None else elem.get("link")
    if name is None:
        raise ModelParameterError(f"joint '{joint.get('name')}' has no <{tag} link=...>")
    return name


def joint_infos(root: ET.Element) -> list[JointInfo]:
    """Every joint of the URDF in file order."""
    out = []
    for j in root.findall("joint"):
        jtype = j.get("type", "")
        limit = j.find("limit")
        free = jtype == "continuous" or limit is None
        out.append(
            JointInfo(
                name=j.get("name", ""),
                type=jtype,
                parent=_link_of(j, "parent"),
                child=_link_of(j, "child"),
                lower=-math.inf if free else _float(limit, "lower", 0.0),
                upper=math.inf if free else _float(limit, "upper", 0.0),
                velocity=_float(limit, "velocity", math.inf),
                effort=_float(limit, "effort", math.inf),
            )
        )
    return out


def select_joints(infos: list[JointInfo], joints: list[str] | None) -> list[JointInfo]:
    """The actuated joints: ``joints`` in the given order, or every movable joint.

    Raises ModelParameterError naming an unknown joint, a fixed one, or one whose type is
    not supported (prismatic, floating, planar).
    """
    by_name = {j.name: j for j in infos}
    if joints is None:
        chosen = [j for j in infos if j.type in _MOVABLE]
    else:
        unknown = [n for n in joints if n not in by_name]
        if unknown:
            raise ModelParameterError(
                f"joints {unknown} are not in the URDF; its joints are {sorted(by_name)}"
            )
        if len(set(joints)) != len(joints):
            raise ModelParameterError(f"joints must not repeat a name, got {list(joints)}")
        chosen = [by_name[n] for n in joints]
    for j in chosen:
        if j.type == "fixed":
            raise ModelParameterError(f"joint '{j.name}' is fixed and cannot be actuated")
        if j.type not in _SUPPORTED:
            raise ModelParameterError(
                f"joint '{j.name}' is {j.type}; only revolute and continuous joints are "
                "supported: leave it out of joints=[...] to freeze it at 0"
            )
    if not chosen:
        raise ModelParameterError("the URDF has no revolute or continuous joint to actuate")
    return chosen


def freeze_unselected(root: ET.Element, selected: list[str]) -> str:
    """The URDF text with every movable joint outside ``selected`` made fixed (at q = 0).

    A joint or inertial without <origin> gets the identity one the URDF format defines as
    default (the backend needs it written out).
    """
    root = ET.fromstring(ET.tostring(root))  # a copy
    for j in root.findall("joint"):
        if j.get("type") in _MOVABLE and j.get("name") not in selected:
            j.set("type", "fixed")
    for elem in [*root.findall("joint"), *root.findall("link/inertial")]:
        if elem.find("origin") is None:
            ET.SubElement(elem, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
    return ET.tostring(root, encoding="unicode")


def link_names(root: ET.Element) -> list[str]:
    return [link.get("name", "") for link in root.findall("link")]
