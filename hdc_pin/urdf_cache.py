"""A cache of passed URDF checks, so that a command does not import yourdfpy for a URDF it has seen.

:func:`hdc_pin.compose.check_urdf` reads a URDF with yourdfpy, whose import
(trimesh, networkx, scipy) costs about half a second of every command's
start-up. A URDF that passed is recorded under the SHA-256 of its text, the
yourdfpy version and :data:`CACHE_VERSION`; the next check of the same text
reads the record instead. Only passed checks are recorded: a bad URDF is
checked again every time and gets its error. A record that cannot be read
or does not parse is ignored (and rewritten).

Where: ``$HDC_PIN_CACHE_DIR``, else ``$XDG_CACHE_HOME/hdc-pin``, else
``~/.cache/hdc-pin``; ``HDC_PIN_CACHE_DIR=off`` turns the cache off. A cache
that cannot be written is not an error: the check is only not recorded.
"""

from __future__ import annotations

import hashlib
import json
import os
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


def _record_path(folder: Path, urdf_text: str) -> Path:
    try:
        version = metadata.version("yourdfpy")
    except metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        version = "none"
    digest = hashlib.sha256(f"{CACHE_VERSION}\0{version}\0{urdf_text}".encode()).hexdigest()
    return folder / f"{digest}.json"


def checked_urdf(urdf_text: str, source: str) -> UrdfSummary:
    """:func:`~hdc_pin.compose.check_urdf` of URDF text, answered from the cache when it passed before.

    Raises:
        ModelError: As :func:`~hdc_pin.compose.check_urdf` (never from the cache).
    """
    folder = cache_folder()
    record = None if folder is None else _record_path(folder, urdf_text)
    if record is not None:
        try:
            facts = json.loads(record.read_text(encoding="utf-8"))
            return UrdfSummary(
                root_link=str(facts["root_link"]),
                total_mass=float(facts["total_mass"]),
                mimic=MappingProxyType({str(k): str(v) for k, v in facts["mimic"].items()}),
                movable_joints=tuple(str(name) for name in facts["movable_joints"]),
            )
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            pass  # no record, or one that does not parse: check again
    summary = check_urdf(urdf_text, source)
    if record is not None:
        facts = {
            "root_link": summary.root_link,
            "total_mass": summary.total_mass,
            "mimic": dict(summary.mimic),
            "movable_joints": list(summary.movable_joints),
        }
        try:
            write_atomically(record, json.dumps(facts))
        except OSError:
            pass  # a read-only cache only costs the next command the check
    return summary
