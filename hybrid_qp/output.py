"""Where a program may write: output paths that never touch a user's files.

The rules, for every directory the program writes as a whole (a run directory, a QP
export, ...):

* ``/``, the working directory and every ancestor of it (``.``, ``..``) are refused outright,
  and so are paths with a NUL character.
* An existing path is refused unless it is a directory this program made (its marker file
  says so, see :func:`made_by_us`) and the caller passes ``force``; even then only the files
  the program writes there are removed, and a directory holding anything else is refused,
  naming the first foreign entry.
* A symbolic link is never followed to be replaced: an existing link is refused.
* A writer holds an exclusive lock (``flock`` on the directory itself) while it writes, so a
  second writer of the same directory is refused instead of mixing its files in.

Everything raises :class:`~hybrid_qp.exceptions.OutputError` naming the path, what was being
done and why; nothing is deleted before every check has passed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

from hybrid_qp.exceptions import OutputError

__all__ = [
    "DirectoryLock",
    "check_new_file",
    "check_output_path",
    "check_replaceable",
    "starts_with",
    "json_marker",
    "made_by_us",
    "own_names",
    "remove_own_directory",
]


def _absolute(p: Path) -> Path:
    """``p`` made absolute and normalised lexically (``..`` resolved, links kept)."""
    return Path(os.path.normpath(Path.cwd() / p))


def _forbidden(p: Path) -> str | None:
    """Why ``p`` may never be an output directory (None when it may be)."""
    a = _absolute(p)
    real = Path(os.path.realpath(a))
    cwd = Path.cwd().resolve()
    for cand in {a, real}:
        if cand == Path(cand.anchor):
            return "it is the root directory"
        if cand == cwd:
            return "it is the working directory"
        if cand in cwd.parents:
            return "it is an ancestor of the working directory"
    return None


def check_output_path(path: str | Path, action: str) -> Path:
    """``path`` (normalised) after the checks every output path passes (NUL, ``/``, cwd, ...).

    Raises:
        OutputError: the path is empty, holds a NUL or is one the rules refuse outright.
    """
    text = os.fspath(path)
    if text == "":
        raise OutputError("''", action, "the path is empty")
    if "\0" in text:
        raise OutputError(repr(text), action, "the path contains a NUL character")
    p = Path(os.path.normpath(text))  # lexically: `a/../b` is b, and no `a` is created
    why = _forbidden(p)
    if why:
        raise OutputError(p, action, f"{why}; name a new directory")
    return p


def made_by_us(path: Path, marker: str, is_ours: Callable[[Path], bool]) -> bool:
    """True when ``path`` is a real directory (not a link) whose ``marker`` file says it is ours.

    ``is_ours(marker_path)`` reads the marker and decides; a marker that cannot be read means
    "not ours".
    """
    if path.is_symlink() or not path.is_dir():
        return False
    m = path / marker
    try:
        return m.is_file() and not m.is_symlink() and is_ours(m)
    except (OSError, ValueError):
        return False


def json_marker(key: str) -> Callable[[Path], bool]:
    """A marker test: the file is a JSON object holding ``key``."""

    def test(p: Path) -> bool:
        try:
            obj = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        return isinstance(obj, dict) and key in obj

    return test


def remove_own_directory(path: Path, own: Callable[[str], bool], action: str, *,
                         dry_run: bool = False) -> None:
    """Delete directory ``path`` whose every entry satisfies ``own(name)``; else delete nothing.

    Subdirectories are entered only when ``own`` accepts their name too (and they are not
    links); the check covers the whole tree before the first removal. ``dry_run`` checks
    only.

    Raises:
        OutputError: a foreign entry (named), a link, or an OS error while removing.
    """
    files: list[Path] = []
    dirs: list[Path] = []

    def scan(d: Path, rel: str) -> None:
        for entry in sorted(os.scandir(d), key=lambda e: e.name):
            name = f"{rel}{entry.name}"
            if not own(name):
                raise OutputError(path, action, f"it holds {name!r}, which this program "
                                                "did not write; nothing was removed")
            if entry.is_dir(follow_symlinks=False):
                scan(Path(entry.path), name + "/")
                dirs.append(Path(entry.path))
            elif entry.is_symlink():
                raise OutputError(path, action, f"it holds the link {name!r}; nothing was "
                                                "removed")
            else:
                files.append(Path(entry.path))

    try:
        scan(path, "")
        if dry_run:
            return
        for f in files:
            f.unlink()
        for d in dirs:
            d.rmdir()
        path.rmdir()
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(path, action, exc.strerror or str(exc)) from None


def own_names(names: Iterable[str], prefixes: Iterable[str] = ()) -> Callable[[str], bool]:
    """``own(name)``: ``name`` is one of ``names`` or starts with one of ``prefixes``."""
    ns, ps = frozenset(names), tuple(prefixes)
    return lambda name: name in ns or name.startswith(ps)


class DirectoryLock:
    """An exclusive, non-blocking ``flock`` on a directory, held until :meth:`release`.

    The lock lives on the directory's inode, so it survives a rename of the directory and
    vanishes with the process (no stale lock files are ever left behind).
    """

    def __init__(self, path: Path, action: str) -> None:
        self.path = path
        self._fd: int | None = None
        try:
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        except OSError as exc:
            raise OutputError(path, action, exc.strerror or str(exc)) from None
        try:
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(path, action, "another process is writing it") from None
        except ImportError:  # no fcntl (Windows): no protection against a second writer
            pass
        self._fd = fd

    @staticmethod
    def is_locked(path: Path) -> bool:
        """True when another open file description holds a lock on directory ``path``."""
        try:
            import fcntl
        except ImportError:
            return False
        try:
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        finally:
            os.close(fd)
        return False

    def release(self) -> None:
        """Drop the lock (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def check_replaceable(path: Path, action: str, *, ours: Callable[[Path], bool],
                      own: Callable[[str], bool], force: bool, kind: str, writer: str,
                      what: str) -> bool:
    """Refuse an existing directory ``path`` unless it is this program's and ``force`` is given.

    ``ours(path)`` recognises the program's output (e.g. :func:`made_by_us`), ``own(name)``
    the entries it writes; ``kind`` names that output in messages (``"run directory"``),
    ``writer`` what writes it (``"run"``), ``what`` what an existing one holds (``"an
    earlier run"``). Nothing is removed here: the caller removes with
    :func:`remove_own_directory` when this returns True.

    Returns:
        False when ``path`` does not exist or is an empty directory (nothing to lose), True
        when it holds only this program's output, unlocked, which ``force`` replaces.

    Raises:
        OutputError: a link, a file, a foreign or locked directory, or no ``force``.
    """
    if not (path.exists() or path.is_symlink()):
        return False
    if path.is_symlink():
        raise OutputError(path, action, "it exists as a symbolic link; name a new directory")
    if not path.is_dir():
        raise OutputError(path, action, "it exists and is not a directory")
    if not any(path.iterdir()):  # an empty directory holds nothing to lose
        return False
    if not ours(path):
        raise OutputError(path, action, f"it exists and is not a {kind} of hybrid_qp; name a "
                                        "new directory")
    if DirectoryLock.is_locked(path):
        raise OutputError(path, action, f"another {writer} is writing it")
    if not force:
        raise OutputError(path, action, f"it holds {what}; pass --force to replace it (or name "
                                        "a new directory)")
    remove_own_directory(path, own, action, dry_run=True)
    return True


def check_new_file(path: str | Path, action: str, *, force: bool,
                   ours: Callable[[Path], bool]) -> Path:
    """``path`` as a Path, checked as the target of a single output file.

    A missing file is fine (its parents are the caller's to create); an existing one is
    replaced only when ``ours(path)`` recognises it as this program's output and ``force``
    is given.

    Raises:
        OutputError: an empty or NUL path, a directory, a link, a foreign file, or an own file
            without ``force``.
    """
    text = os.fspath(path)
    if text == "" or "\0" in text:
        raise OutputError(repr(text), action, "the path is empty or contains a NUL character")
    p = Path(text)
    if p.is_symlink():
        raise OutputError(p, action, "it exists as a symbolic link; name a new file")
    if not p.exists():
        return p
    if p.is_dir():
        raise OutputError(p, action, "it is a directory; name a file")
    try:
        mine = p.is_file() and ours(p)
    except (OSError, ValueError):
        mine = False
    if not mine:
        raise OutputError(p, action, "it exists and was not written by hybrid_qp; name a new "
                                     "file")
    if not force:
        raise OutputError(p, action, "it exists (written by hybrid_qp earlier); pass --force "
                                     "to replace it")
    return p


def starts_with(text: str, limit: int = 4096) -> Callable[[Path], bool]:
    """An ``ours`` test: the file's first ``limit`` bytes contain ``text``."""

    def test(p: Path) -> bool:
        with p.open("rb") as fh:
            return text.encode() in fh.read(limit)

    return test
