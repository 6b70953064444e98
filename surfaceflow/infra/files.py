"""Safe writes: a result appears whole under its final name or not at all, and a directory is
worked on by one surfaceflow process at a time."""
from __future__ import annotations

import fcntl
import os
import tomllib
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError

LOCK_NAME = ".surfaceflow.lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_temporaries(final: Path) -> None:
    """Temporaries left by a killed writer (their process is gone) are removed before a new write."""
    for stale in final.parent.glob(f".{final.name}.tmp-*"):
        pid = stale.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            stale.unlink(missing_ok=True)


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    The temporary file lives in the same directory (so the rename is atomic on POSIX) and is removed if the block
    raises, so an interrupted write never leaves a half file under the final name and never damages a previous good
    file.

    Parameters
    ----------
    path : str or path-like
        The final name; its directory is created if missing.

    Yields
    ------
    pathlib.Path
        The temporary path.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(final)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)



def write_text_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temp file, fsync, rename).

    Parameters
    ----------
    path : str or path-like
    text : str
    """
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


@contextmanager
def directory_lock(directory):
    """Hold an exclusive lock on ``directory`` (a lock file inside it) for the block.

    The lock goes with the process that held it, however it ends (flock).

    Parameters
    ----------
    directory : str or path-like
        Created if missing.

    Yields
    ------
    None

    Raises
    ------
    InputError
        At once, with one line, when another process holds the lock.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    fd = os.open(directory / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "another process"
            raise InputError(f"{directory}: in use by another surfaceflow process (pid {holder}); "
                             "wait for it or choose another directory") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)


def lock_held(directory) -> bool:
    """Whether another process holds the :func:`directory_lock` of ``directory`` now.

    A probe: the lock is taken and released at once when free.

    Parameters
    ----------
    directory : str or path-like

    Returns
    -------
    bool
    """
    lock = Path(directory) / LOCK_NAME
    if not lock.exists():
        return False
    fd = os.open(lock, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def refuse_links(directory, names) -> None:
    """Refuse to write through a symbolic link planted under one of ``names`` in ``directory``.

    Parameters
    ----------
    directory : str or path-like
    names : iterable of str

    Raises
    ------
    InputError
        Where one of them is a symbolic link.
    """
    for name in names:
        path = Path(directory) / name
        if path.is_symlink():
            raise InputError(f"{path}: is a symbolic link (to {os.readlink(path)}); surfaceflow writes only regular "
                             "files inside the run directory")


def parse_toml(text: str, what: str) -> dict:
    """``text`` parsed as TOML.

    Parameters
    ----------
    text : str
    what : str
        What the text is, for the message (e.g. "scene file 'x.toml'").

    Returns
    -------
    dict

    Raises
    ------
    InputError
        One line naming ``what``, for malformed TOML.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{what}: malformed TOML: {' '.join(str(exc).split())}") from None


def read_toml(path, what: str) -> dict:
    """The TOML file ``path`` parsed (:func:`parse_toml`).

    Parameters
    ----------
    path : str or path-like
    what : str
        What the file is, for the message.

    Returns
    -------
    dict

    Raises
    ------
    InputError
        One line naming ``what`` and the path when it cannot be read, or for malformed TOML.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} {str(path)!r}: cannot read ({exc.__class__.__name__})") from None
    return parse_toml(text, f"{what} {str(path)!r}")
