"""Output files: checked before any work is done, then written atomically.

Every output of hdc-pin is either left as it was or replaced whole
(:func:`write_atomically`). :func:`check_output_file` runs before the work
that produces an output (planning, a replay, figures), so a path that cannot
be written, or one that would overwrite an input, is refused at once with
:class:`~hdc_pin.exceptions.OutputError`, and nothing is left behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from .exceptions import OutputError


def write_atomically(path: str | os.PathLike[str], data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` through a temporary file and a rename.

    The temporary file sits in the target's folder (created if missing), so
    the rename is atomic; it gets the permissions of an ordinary new file.

    Raises:
        OSError: The folder or the file cannot be written (the target is unchanged).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; an output is an ordinary file
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _temporary_copy(path: Path, data: str | bytes) -> str:
    """``data`` written and synced to a new temporary file beside ``path``; returns its name (removed on failure)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return tmp


def write_outputs_together(outputs: dict[Path, str | bytes], what: str) -> None:
    """Write several files as one: all of them, or none (each one left as it was).

    Every file is first written in full to a temporary file beside it (where
    a full disk or a write error shows); only when all are written are they
    renamed into place. A rename that fails puts the files already replaced
    back (their previous contents are kept as hard links until then).

    Raises:
        OutputError: The first file that cannot be written; no target is changed.
    """
    temporaries: dict[Path, str] = {}
    backups: dict[Path, str | None] = {}
    current = None
    try:
        for path, data in outputs.items():
            current = path
            temporaries[path] = _temporary_copy(Path(path), data)
        for path, tmp in temporaries.items():
            current = path
            backup = None
            if os.path.isfile(path):  # keep the old contents until every file is in place
                backup = tmp + ".previous"
                os.link(path, backup)
            backups[path] = backup
            os.replace(tmp, path)
    except OSError as e:
        for path, backup in backups.items():  # undo the renames already done
            with contextlib.suppress(OSError):
                if backup is None:
                    os.unlink(path)
                else:
                    os.replace(backup, path)
        for tmp in temporaries.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise OutputError(current, f"cannot write {what} ({e.strerror or e}); none of its files was written") from e
    finally:
        for backup in backups.values():
            if backup is not None:
                with contextlib.suppress(OSError):
                    os.unlink(backup)


def write_output(path: str | os.PathLike[str], data: str | bytes, what: str) -> None:
    """:func:`write_atomically`, with a failure reported as the output ``what`` that cannot be written.

    Raises:
        OutputError: ``path``: "cannot write <what> (<reason>)"; the target is unchanged.
    """
    try:
        write_atomically(path, data)
    except OSError as e:
        raise OutputError(path, f"cannot write {what} ({e.strerror or e})") from e


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """True if the two paths name one file (through links too, when both exist)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): compare the resolved names
        return Path(a).resolve() == Path(b).resolve()


def check_output_file(path: str | os.PathLike[str], inputs: Iterable[tuple[str, str | os.PathLike[str]]] = ()) -> Path:
    """Check that :func:`write_atomically` can write ``path``, without leaving anything behind.

    The target must not be a folder or another non-regular file (a device
    would be replaced by a file), must not be one of ``inputs``, and its
    folder must accept a new file. Missing parent folders are created for
    the test and removed again (they are created for good by the write).

    Args:
        path: The output file.
        inputs: ``(what, path)`` of the files the command reads (scenario,
            URDF, SRDF, meshes, plan): none of them may be overwritten.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: Naming ``path`` and the reason.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(path, "is a folder, not a file")
    if path.exists() and not path.is_file():
        raise OutputError(path, "exists and is not a regular file")
    for what, source in inputs:
        if same_file(path, source):
            raise OutputError(path, f"is an input file ({what}); it would be overwritten: choose another output name")
    folder = path.parent
    missing: list[Path] = []
    while not folder.exists():
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    if folder.exists() and not folder.is_dir():
        raise OutputError(path, f"cannot create its folder: {folder} is not a folder")
    created: list[Path] = []
    try:
        for new in reversed(missing):
            try:
                new.mkdir()
            except OSError as e:
                raise OutputError(path, f"cannot create the folder {new} ({e.strerror or e})") from None
            created.append(new)
        try:
            fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            os.close(fd)
            os.unlink(probe)
        except OSError as e:
            raise OutputError(path, f"cannot write in the folder {path.parent} ({e.strerror or e})") from None
    finally:
        for new in reversed(created):
            with contextlib.suppress(OSError):
                new.rmdir()
    return path
