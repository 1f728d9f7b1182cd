"""Output paths checked before any work starts: a bad ``--out`` or ``--save`` is one line, not a lost run."""

from __future__ import annotations

import os
from pathlib import Path


def _nearest_existing(path: Path) -> Path:
    probe = path.absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def check_output_dir(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` as a folder that exists or can be created, and is writable.

    Nothing is left behind (a probe file is created in the nearest existing folder and removed at
    once). :param what: the argument's name for the message (``"--out"``).
    :raises ValueError: one line naming ``what`` and ``path``: a file is in the way (``path`` itself
        or a parent), or the folder that would hold it is not writable.
    """
    p = Path(path)
    if str(path) == "":
        raise ValueError(f"{what} must be a folder, got an empty path")
    base = _nearest_existing(p)
    if not base.is_dir():
        where = "is a file" if base == p.absolute() else f"is under the file {base}"
        raise ValueError(f"{what} {p}: {where}; give a folder")
    if not os.access(base, os.W_OK | os.X_OK) or not _can_create_in(base):
        raise ValueError(f"{what} {p}: {'not writable' if base == p.absolute() else f'{base} is not writable'}")
    return p


def _can_create_in(folder: Path) -> bool:
    """Whether a file can really be created in ``folder`` (``os.access`` says yes to root under
    ``/proc`` or on a read-only mount): create a temporary file there and remove it at once."""
    import tempfile

    try:
        fd, name = tempfile.mkstemp(prefix=".sb3-iql-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True


def check_output_file(path: str | os.PathLike[str], what: str, suffix: str = "") -> Path:
    """``path`` as a file that can be written (its folder exists or can be created and is writable).

    :param suffix: appended when ``path`` has none (SB3 saves ``model`` as ``model.zip``).
    :raises ValueError: one line naming ``what``: ``path`` is a folder, or its folder is not usable.
    """
    p = Path(path)
    if str(path) == "":
        raise ValueError(f"{what} must be a file name, got an empty path")
    target = p.with_name(p.name + suffix) if suffix and not p.suffix else p
    for candidate in (p, target):
        if candidate.is_dir():
            raise ValueError(f"{what} {candidate}: is a folder; give a file name (e.g. {candidate / 'model'})")
    check_output_dir(target.parent, f"{what} {target}: its folder")
    return target
