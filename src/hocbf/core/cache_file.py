"""A cached library opened once: checked through its file descriptor, loaded from it.

Checking a path and then handing the same path to ``dlopen`` leaves a window: where
another user can rename entries above the cache (its parent folder), a rename-exchange
between the check and the load puts their library under the checked name, and its
constructor runs inside ``dlopen``. So the folder and the file are each opened once
(``O_NOFOLLOW``; a symlink, FIFO or device is never followed or waited on), every check
is made on the open descriptors (``fstat``: owner, mode, regular file; the file's bytes
read through the descriptor), and the library is loaded from that descriptor
(``/proc/self/fd/N``, the very inode checked, named through a link in this process's
private folder). The descriptor stays open for the process (one per library file; a
library loaded again reuses it).

Every library this package builds ends with a trailer (:func:`seal`): a magic word, the
size of the code before it and the SHA-256 of that code. A truncated or altered file
(a full disk, a crash, a copy cut short) fails that check before anything is mapped
(``dlopen`` of a truncated ELF file dies with SIGBUS) and is rebuilt. The trailer is no
authentication: who can write the folder can write a valid trailer; trust rests on the
owner and mode checks (:mod:`hocbf.core.compile_cache`).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import struct
from dataclasses import dataclass
from pathlib import Path

from hocbf.core.compile_cache import fd_unsafe_reason, private_dir

MAGIC = b"HOCBFLIB"
TRAILER = struct.Struct(f"<{len(MAGIC)}sQ32s")  # magic, code size [bytes], SHA-256 of code
# Where the running process's descriptors can be opened by name (Linux, most BSDs with
# fdescfs); elsewhere the checked bytes are copied into this process's private folder.
FD_DIR = Path("/proc/self/fd")


class UntrustedLibraryError(Exception):
    """The file (or its folder) must not be loaded; ``str(err)`` says why."""


class DamagedLibraryError(Exception):
    """The file is ours but not a whole library built here (rebuild it)."""


@dataclass(frozen=True)
class OpenLibrary:
    """A checked library: ``load_path`` names the checked inode (keep ``fd`` open)."""

    fd: int
    load_path: Path


# (st_dev, st_ino, st_size, st_mtime_ns) -> the checked library: a file of ours is
# replaced by rename (a new inode), never rewritten in place, so an unchanged identity
# is unchanged content, and one descriptor serves every load of it in this process.
_OPEN: dict[tuple[int, int, int, int], OpenLibrary] = {}


def seal(code: bytes) -> bytes:
    """``code`` with its trailer (see the module docstring)."""
    return code + TRAILER.pack(MAGIC, len(code), hashlib.sha256(code).digest())


def _open_nofollow(path: Path, flags: int, dir_fd: int | None = None) -> int:
    name = path.name if dir_fd is not None else str(path)
    try:
        return os.open(name, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, dir_fd=dir_fd)
    except OSError as err:
        if os.path.islink(path):
            raise UntrustedLibraryError(f"{path} is a symlink") from err
        raise


def open_library(library: Path) -> OpenLibrary | None:
    """``library`` opened once and checked, ready to load; None if it does not exist.

    Raises:
        UntrustedLibraryError: the folder or the file is a symlink, not this user's, writable by
            group or others, or the file is not a regular file.
        DamagedLibraryError: its trailer is missing or does not match its bytes
            (truncated, altered).
    """
    folder_fd = _open_nofollow(library.parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        reason = fd_unsafe_reason(os.fstat(folder_fd), library.parent)
        if reason is not None:
            raise UntrustedLibraryError(reason)
        try:
            fd = _open_nofollow(library, os.O_RDONLY, dir_fd=folder_fd)
        except FileNotFoundError:
            return None
    finally:
        os.close(folder_fd)
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise UntrustedLibraryError(f"{library} is not a regular file (mode {info.st_mode:o})")
        reason = fd_unsafe_reason(info, library)
        if reason is not None:
            raise UntrustedLibraryError(reason)
        key = (info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns)
        known = _OPEN.get(key)
        if known is not None:
            os.close(fd)
            return known
        _check_trailer(fd, info.st_size, library)
        opened = OpenLibrary(fd, _load_path(fd, library))
    except BaseException:
        os.close(fd)
        raise
    _OPEN[key] = opened
    return opened


def _check_trailer(fd: int, size: int, library: Path) -> None:
    """The bytes read through ``fd`` end with their own trailer, or DamagedLibraryError."""
    if size < TRAILER.size:
        raise DamagedLibraryError(f"{library} is {size} bytes long, shorter than its trailer")
    data = bytearray()
    while len(data) < size:
        chunk = os.pread(fd, min(1 << 20, size - len(data)), len(data))
        if not chunk:
            break
        data += chunk
    if len(data) != size:
        raise DamagedLibraryError(f"{library}: read {len(data)} of {size} bytes")
    magic, code_size, digest = TRAILER.unpack_from(data, size - TRAILER.size)
    if magic != MAGIC or code_size != size - TRAILER.size:
        raise DamagedLibraryError(
            f"{library} has no valid trailer (truncated, or not built by hocbf)"
        )
    if hashlib.sha256(memoryview(data)[:code_size]).digest() != digest:
        raise DamagedLibraryError(f"{library}: its SHA-256 does not match its trailer (altered)")


def _load_path(fd: int, library: Path) -> Path:
    """A name ``dlopen`` resolves to the inode open as ``fd``: in this process's own 0700
    folder, a link to ``/proc/self/fd/N`` (CasADi's loader wants a name ending in .so)."""
    if FD_DIR.is_dir():
        link = private_dir() / f"fd{fd}_{library.name}"
        if os.path.lexists(link):
            os.unlink(link)
        os.symlink(FD_DIR / str(fd), link)
        return link
    # no descriptor names: a copy of the checked bytes in this process's own 0700 folder
    # (from the descriptor, so the copy is of what was checked)
    copy = private_dir() / f"{os.getpid()}_{fd}_{library.name}"
    with os.fdopen(os.dup(fd), "rb") as src, open(copy, "xb") as dst:
        src.seek(0)
        shutil.copyfileobj(src, dst)
    os.chmod(copy, 0o700)
    return copy
