"""Where commands write: output paths checked before any work, inputs never written, paired files together.

- :func:`output_file` / :func:`output_dir`: refuse (``ConfigError`` naming the flag) an output path
  under a regular file, a file path that is an existing folder, a folder path that is a file, and an
  output that is one of the command's inputs; the parent folders are created.
- :func:`write_together`: several files that belong together (a tracking results file and its
  detection twin) are written to temporaries beside their destinations and renamed into place only
  once all are written, so a failure leaves the previous files (or none), never one without the other.
- :func:`replace_dir`: build a folder in a temporary sibling and swap it in whole (``letvic simulate
  --overwrite``): the old contents are removed only after the new folder is complete.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from letvic.errors import ConfigError


def _blocking_file(path: Path) -> Path | None:
    """The first ancestor of ``path`` that exists and is not a folder (None when there is none)."""
    for parent in list(reversed(path.parents)):
        if parent.exists() and not parent.is_dir():
            return parent
    return None


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def output_dir(path: str | Path, flag: str) -> Path:
    """``path`` as an output folder, created with its parents.

    Raises:
        ConfigError: ``path`` or one of its parents is an existing regular file.
    """
    path = Path(path)
    blocker = _blocking_file(path / "x")
    if blocker is not None:
        raise ConfigError(f"{flag} {path}: {blocker} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{flag} {path}: cannot create the folder ({exc.strerror or exc})") from None
    return path


def output_file(path: str | Path, flag: str, inputs: Iterable[str | Path] = ()) -> Path:
    """``path`` as an output file; its parent folder is created.

    Args:
        path: the file to be written.
        flag: the command-line flag that named it (for the message).
        inputs: files the command reads; writing onto one of them is refused.

    Raises:
        ConfigError: ``path`` is an existing folder, lies under a regular file, or is one of ``inputs``.
    """
    path = Path(path)
    for source in inputs:
        if _same(path, Path(source)):
            raise ConfigError(f"{flag} {path}: is also an input of this command; it would be overwritten "
                              "(write the output elsewhere)")
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a folder; expected a file path")
    blocker = _blocking_file(path)
    if blocker is not None:
        raise ConfigError(f"{flag} {path}: {blocker} is a file, not a folder")
    output_dir(path.parent, flag)
    return path


def write_together(writes: list[tuple[Path, Callable[[Path], object]]]) -> list[Path]:
    """Write each ``(destination, write(temporary_path))`` to a temporary beside it, then rename all into place.

    Returns the destinations. On any failure the temporaries are removed and the destinations are
    left as they were.
    """
    temporaries: list[tuple[str, Path]] = []
    try:
        for dest, write in writes:
            fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
            os.close(fd)
            temporaries.append((tmp, dest))
            write(Path(tmp))
        for tmp, dest in temporaries:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600
        for tmp, dest in temporaries:
            os.replace(tmp, dest)
    except BaseException:
        for tmp, _ in temporaries:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise
    return [dest for dest, _ in writes]


def replace_dir(path: str | Path, build: Callable[[Path], object]) -> object:
    """Run ``build(folder)`` on a fresh temporary sibling of ``path``, then make it ``path`` (whatever was
    there is removed only after ``build`` succeeded). Returns what ``build`` returned."""
    path = Path(path)
    parent = output_dir(path.absolute().parent, "output")
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.new-", dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp creates 0700; the folder gets ordinary permissions
    try:
        result = build(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists() or path.is_symlink():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=parent))
        os.replace(path, old / "contents")
    os.replace(tmp, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return result
