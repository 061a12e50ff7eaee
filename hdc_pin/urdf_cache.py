"""A cache of passed URDF checks, so that a command does not import yourdfpy for a URDF it has seen.

:func:`hdc_pin.compose.check_urdf` reads a URDF with yourdfpy, whose import
(trimesh, networkx, scipy) costs about half a second of every command's
start-up. A URDF that passed is recorded under the SHA-256 of its text, the
yourdfpy version and :data:`CACHE_VERSION`; the next check of the same text
reads the record instead. Only passed checks are recorded: a bad URDF is
checked again every time and gets its error. A record that cannot be read
or does not parse is ignored (and rewritten).

A record may save work, never change a verdict. It names the checker
(:data:`CACHE_VERSION` and the yourdfpy version) and the SHA-256 of the URDF
text it stands for, and its facts must be exactly those a quick parse of the
text with the standard library finds (:func:`quick_facts`: every link mass and
inertia finite, every axis usable, names unique, one tree, the root link, the
mimic relations, the movable joints, the total mass). Any doubt (another
checker, another digest, other facts, a value the quick parse refuses, a
record that is not a small regular file: a FIFO is never waited on) and the
URDF is checked again in full.

Where: ``$HDC_PIN_CACHE_DIR``, else ``$XDG_CACHE_HOME/hdc-pin``, else
``~/.cache/hdc-pin``; ``HDC_PIN_CACHE_DIR=off`` turns the cache off. A cache
that cannot be written is not an error: the check is only not recorded.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path
from types import MappingProxyType

from .compose import UrdfSummary, check_urdf
from .files import write_atomically

#: Bump when :func:`~hdc_pin.compose.check_urdf` checks more or returns more.
CACHE_VERSION = 1


def cache_folder() -> Path | None:
    """The folder of the records, or None when the cache is off."""
    chosen = os.environ.get("HDC_PIN_CACHE_DIR")
    if chosen is not None:
        return None if chosen.strip().lower() in ("", "off", "0", "false", "no") else Path(chosen) / "urdf-checks"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hdc-pin" / "urdf-checks"


#: Largest record read back [bytes] (a record holds a few joint names).
MAX_RECORD_BYTES = 1 << 20


def checker_version() -> str:
    """What made a record: the cache format and the yourdfpy version."""
    try:
        version = metadata.version("yourdfpy")
    except metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        version = "none"
    return f"{CACHE_VERSION}/yourdfpy-{version}"


def _record_path(folder: Path, urdf_text: str) -> Path:
    digest = hashlib.sha256(f"{checker_version()}\0{urdf_text}".encode()).hexdigest()
    return folder / f"{digest}.json"


def _finite(text: str | None, default: float | None = None) -> float | None:
    try:
        value = float(text) if text is not None else default
    except ValueError:
        return None
    return value if value is not None and math.isfinite(value) else None


def quick_facts(urdf_text: str) -> dict | None:
    """The facts of :class:`~hdc_pin.compose.UrdfSummary` from a standard-library parse of the text,
    or None when anything :func:`~hdc_pin.compose.check_urdf` refuses (or might) is seen.

    Checks what ``check_urdf`` checks: masses finite and >= 0, inertia entries
    finite, axes of moving joints finite and not zero, unique link and joint
    names, joints naming existing links, mimic joints following existing
    joints, one root, no loop.
    """
    try:
        root = ET.fromstring(urdf_text.lstrip("\ufeff"))
    except (ET.ParseError, ValueError):
        return None
    if root.tag != "robot":
        return None
    links = root.findall("link")
    names = [link.get("name") for link in links]
    masses = []
    for link in links:
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is not None:
            value = _finite(mass.get("value"), 0.0)
            if value is None or value < 0:
                return None
            masses.append(value)
        inertia = inertial.find("inertia")
        if inertia is not None and any(_finite(inertia.get(k), 0.0) is None for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")):
            return None
    joints = root.findall("joint")
    joint_names = [joint.get("name") for joint in joints]
    if None in names or None in joint_names or len(set(names)) != len(names) or len(set(joint_names)) != len(joint_names):
        return None
    parent_of, mimic = {}, {}
    for joint in joints:
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None or parent.get("link") not in names or child.get("link") not in names:
            return None
        if child.get("link") in parent_of:
            return None
        parent_of[child.get("link")] = parent.get("link")
        if joint.get("type") in ("revolute", "continuous", "prismatic", "planar"):
            axis = joint.find("axis")
            try:
                xyz = [float(v) for v in (axis.get("xyz", "1 0 0") if axis is not None else "1 0 0").split()]
            except ValueError:
                return None
            if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz) or not any(xyz):
                return None
        follows = joint.find("mimic")
        if follows is not None:
            if follows.get("joint") not in joint_names:
                return None
            mimic[joint.get("name")] = follows.get("joint")
    roots = [name for name in names if name not in parent_of]
    if len(roots) != 1:
        return None
    for name in names:  # every link leads up to the root without a loop
        seen = set()
        while name in parent_of:
            if name in seen:
                return None
            seen.add(name)
            name = parent_of[name]
    return {
        "root_link": roots[0],
        "total_mass": math.fsum(masses),
        "mimic": mimic,
        "movable_joints": [joint.get("name") for joint in joints if joint.get("type") != "fixed"],
    }


def _read_record(record: Path) -> dict | None:
    """A record's JSON object, or None: only a small regular file is read (never a FIFO or a device)."""
    try:
        fd = os.open(record, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(f.fileno())
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_RECORD_BYTES:
            return None
        data = f.read(MAX_RECORD_BYTES + 1)
    try:
        facts = json.loads(data.decode("utf-8"))
    except (ValueError, RecursionError):
        return None
    return facts if isinstance(facts, dict) else None


def _summary_from_record(record: Path, urdf_text: str) -> UrdfSummary | None:
    """The summary a record holds, if it is bound to this text and checker and its facts are the text's."""
    facts = _read_record(record)
    if facts is None or facts.get("checker") != checker_version():
        return None
    if facts.get("urdf_sha256") != hashlib.sha256(urdf_text.encode()).hexdigest():
        return None
    quick = quick_facts(urdf_text)
    if quick is None:
        return None
    try:
        same = (
            facts["root_link"] == quick["root_link"]
            and facts["mimic"] == quick["mimic"]
            and facts["movable_joints"] == quick["movable_joints"]
            and isinstance(facts["total_mass"], (int, float))
            and math.isclose(facts["total_mass"], quick["total_mass"], rel_tol=1e-12, abs_tol=1e-12)
        )
    except (KeyError, TypeError):
        return None
    if not same:
        return None
    return UrdfSummary(
        root_link=quick["root_link"],
        total_mass=float(facts["total_mass"]),
        mimic=MappingProxyType(dict(quick["mimic"])),
        movable_joints=tuple(quick["movable_joints"]),
    )


def checked_urdf(urdf_text: str, source: str) -> UrdfSummary:
    """:func:`~hdc_pin.compose.check_urdf` of URDF text, answered from the cache when it passed before.

    Raises:
        ModelError: As :func:`~hdc_pin.compose.check_urdf` (never from the cache).
    """
    folder = cache_folder()
    record = None if folder is None else _record_path(folder, urdf_text)
    if record is not None:
        cached = _summary_from_record(record, urdf_text)
        if cached is not None:
            return cached
    summary = check_urdf(urdf_text, source)
    if record is not None:
        facts = {
            "checker": checker_version(),
            "urdf_sha256": hashlib.sha256(urdf_text.encode()).hexdigest(),
            "root_link": summary.root_link,
            "total_mass": summary.total_mass,
            "mimic": dict(summary.mimic),
            "movable_joints": list(summary.movable_joints),
        }
        try:
            if not record.is_symlink() and (not record.exists() or record.is_file()):  # never replace a FIFO or a link
                write_atomically(record, json.dumps(facts))
        except OSError:
            pass  # a read-only cache only costs the next command the check
    return summary
