"""Files that are whole or absent: written beside their target, fsynced, then moved over it with ``os.replace``.

A writer killed part way leaves the previous file untouched and, at worst, a temporary sibling named after its
process and host (``.NAME.tmp-PID-HOST-HEX...``), which the next write on that host to the same target removes once
that process is gone.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
import re
import socket
import time
import uuid
import zipfile
import zlib
from collections.abc import Iterator
from typing import IO, Any

import filelock
import numpy as np

_TEMP = re.compile(r"\.tmp-(\d+)-([0-9a-f]{8})-[0-9a-f]{8,32}")
# Writers are told apart by host and process: a folder shared between machines never has another host's files cleaned.
HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def pid_alive(pid: int) -> bool:
    """Whether a process of this id runs on this machine (a temporary file's writer)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def temp_tag() -> str:
    """``.tmp-PID-HOST-HEX``: the mark of a temporary file or folder of this process on this host."""
    return f".tmp-{os.getpid()}-{HOST}-{uuid.uuid4().hex[:12]}"


def writer_pid(name: str) -> int | None:
    """The process id in a temporary name made with :func:`temp_tag` on this host, or ``None`` (not a temporary
    name, or another host's: whether its writer lives cannot be known from here)."""
    match = _TEMP.search(name)
    return int(match.group(1)) if match and match.group(2) == HOST else None


def fsync_path(path: str) -> None:
    """Flush a file (or a folder's entries) to disk; a no-op where the platform refuses."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def remove_stale_temps(target: str) -> list[str]:
    """Remove the temporary files beside ``target`` (of any file of its folder: a checkpoint's name changes with each
    save) left by writers of this host that died; returns what was removed."""
    folder = os.path.dirname(os.path.abspath(target))
    removed = []
    with contextlib.suppress(FileNotFoundError):
        for entry in os.listdir(folder):
            pid = writer_pid(entry)
            if entry.startswith(".") and pid is not None and not pid_alive(pid):
                with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                    os.remove(os.path.join(folder, entry))
                    removed.append(entry)
    return removed


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path beside ``target`` (same folder, same suffix); when the block ends without error the
    file written there is fsynced and moved over ``target`` in one ``os.replace``. On error it is removed and
    ``target`` is left as it was."""
    target = os.fspath(target)
    folder, name = os.path.split(os.path.abspath(target))
    os.makedirs(folder, exist_ok=True)
    remove_stale_temps(target)
    suffix = pathlib.Path(name).suffix
    tmp = os.path.join(folder, f".{name}{temp_tag()}{suffix}")
    try:
        yield tmp
        fsync_path(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise
    fsync_path(folder)


@contextlib.contextmanager
def atomic_open(target: str | os.PathLike, mode: str = "w", **kwargs: Any) -> Iterator[IO]:
    """``open(target, mode)`` whose content appears at ``target`` whole, or not at all (see :func:`atomic_path`)."""
    with atomic_path(target) as tmp, open(tmp, mode, **kwargs) as f:
        yield f


def sb3_path(path: str | os.PathLike, suffix: str) -> str:
    """The file SB3's ``save`` writes for ``path``: ``.suffix`` added when the path has none."""
    path = pathlib.Path(path)
    return str(path if path.suffix else pathlib.Path(f"{path}.{suffix}"))


def saved_model_data(path: Any) -> dict[str, Any] | None:
    """The ``data`` entry (JSON) of an SB3 model zip, read alone (small, without the networks), or ``None`` when
    ``path`` is a file object or not a readable SB3 zip."""
    if not isinstance(path, (str, os.PathLike)):
        return None
    try:
        with zipfile.ZipFile(sb3_path(path, "zip")) as archive:
            return json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


class Drained(RuntimeError):
    """A run stopped by a drain request (a ``DRAIN`` file in its run folder) before all its work had finished:
    nothing is lost, and the same command goes on."""


class InUseError(RuntimeError):
    """Another process holds the :func:`exclusive_use` of a path."""


def _pid_namespace() -> str:
    """This process's PID namespace as filelock's records write it after ``?pidns-`` (empty: the host's own)."""
    try:
        inode = os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        return ""
    return "" if inode == 0xEFFFFFFC else f"{inode:x}"  # (Linux's inode of the initial PID namespace)


def _holder(lock: filelock.MarkerSoftFileLock, path: str) -> str:
    """Who holds ``path``, as its owner record (filelock's) says, and since when (the record's write)."""
    owner = lock.owner
    if owner is None:
        return "an unknown process (its lock file does not read)"
    try:
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(os.stat(path).st_mtime))
    except OSError:
        since = "?"
    # (filelock's record: the host name, and in a container the PID namespace after "?pidns-")
    host, _, namespace = owner.hostname.partition("?pidns-")
    if host != socket.gethostname():
        return f"process {owner.pid} on another machine ({owner.hostname}) since {since}"
    if namespace != _pid_namespace():
        return f"process {owner.pid} of another container on this machine since {since}"
    return f"process {owner.pid} on this machine since {since}"


def _legacy_holder(path: str) -> dict[str, Any] | None:
    """The holder a lock file of sb3-offline before filelock names (JSON: pid, host, started), or ``None``."""
    try:
        with open(path) as f:
            holder = json.load(f)
    except (OSError, ValueError):
        return None
    return holder if isinstance(holder, dict) and isinstance(holder.get("pid"), int) else None


def _take_over_legacy(path: str, what: str) -> None:
    """A lock file of the format before filelock: taken over (removed) when its process of this host is gone, else
    refused naming it, as that version did."""
    holder = _legacy_holder(path)
    if holder is None:
        return
    here = holder.get("host") == HOST
    if here and not pid_alive(holder["pid"]):
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)
        return
    where = "on this machine" if here else "on another machine"
    raise InUseError(f"{what} is in use by process {holder['pid']} {where} since {holder.get('started', '?')}: wait "
                     f"for it or stop it. If it is gone, remove {path}.")  # fmt: skip


@contextlib.contextmanager
def exclusive_use(path: str | os.PathLike, what: str, timeout: float = 0) -> Iterator[bool]:
    """Hold ``path`` for the block (filelock's :class:`~filelock.MarkerSoftFileLock`: a lock file that records its
    holder's pid, host and process start), so that a second process asking for it is refused with
    :class:`InUseError` naming the holder, instead of doing the same work beside the first. A lock left by a process
    of this host that no longer lives (a killed driver or writer) is taken over, by filelock (and one in the format of
    sb3-offline before it, here); one of another host is refused with how to remove it (whether its holder lives
    cannot be known from here); an unreadable one is refused, unless ``timeout`` (seconds to wait for the lock) lets
    filelock see it unchanged for 2 s, when it is taken over. Within a block that holds it, the same process may ask
    again (the outer block releases it). Yields whether this block took it (``False`` inside an outer one)."""
    path = os.fspath(path)
    lock = filelock.MarkerSoftFileLock(path, timeout=0, thread_local=False, is_singleton=True)
    outer = lock.is_locked
    if not outer:
        _take_over_legacy(path, what)
    try:
        lock.acquire(timeout=timeout)
    except filelock.Timeout:
        raise InUseError(f"{what} is in use by {_holder(lock, path)}: wait for it or stop it. If it is gone, "
                         f"remove {path}.") from None  # fmt: skip
    try:
        yield not outer
    finally:
        lock.release()


class DamagedFileError(ValueError):
    """A file this package wrote does not read (truncated, corrupted, edited by hand): the message names it and what
    to do."""


def damaged(path: str | os.PathLike, error: BaseException, fix: str) -> DamagedFileError:
    """The one-line error of a damaged file: its path, what reading it found, and ``fix``."""
    return DamagedFileError(f"{os.fspath(path)} is damaged ({type(error).__name__}: {error}): {fix}")


def read_json(path: str | os.PathLike, fix: str) -> Any:
    """``json.load`` of ``path``; a file that does not parse raises :class:`DamagedFileError` naming it and ``fix``
    (a missing file raises ``FileNotFoundError`` as it is)."""
    with open(path, "rb") as f:
        text = f.read()
    try:
        return json.loads(text)
    except ValueError as e:  # (JSONDecodeError, UnicodeDecodeError)
        raise damaged(path, e, fix) from None


def read_npz(path: str | os.PathLike, fix: str) -> dict[str, Any]:
    """Every array of the ``.npz`` file ``path``, read whole (so a truncated member is found here, not later); a file
    that does not read raises :class:`DamagedFileError` naming it and ``fix``."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{os.fspath(path)} does not exist")
    try:
        with np.load(path) as saved:
            return {name: saved[name] for name in saved.files}
    except (zipfile.BadZipFile, EOFError, zlib.error, ValueError, OSError) as e:
        raise damaged(path, e, fix) from None
