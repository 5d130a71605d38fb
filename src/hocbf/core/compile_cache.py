"""Where compiled libraries are cached, and when that cache may be trusted.

Compiled code is cached on disk (``$HOCBF_CACHE_DIR``, else ``$XDG_CACHE_HOME/hocbf``,
else ``~/.cache/hocbf``); :mod:`hocbf.core.compiled` builds and loads it.

Loading a library runs its code (constructors run inside ``dlopen``, before any check),
so the cache is trusted only when no one else can write it: the folder is created 0700;
a folder or library not owned by this user, writable by group or others, or a symlink,
is never loaded. Then a warning (once per folder) says so, and the library is built in
a fresh private folder for this process instead (removed at exit). Each check is made
on the open file, which is then loaded by its descriptor, so a file swapped in after the
check is never the one loaded; a truncated or altered library is rebuilt
(:mod:`hocbf.core.cache_file`).
"""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import stat
import tempfile
import warnings
from pathlib import Path


def cache_dir() -> Path:
    """Folder of compiled libraries (created on demand, mode 0700; see :func:`unsafe_reason`)."""
    explicit = os.environ.get("HOCBF_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hocbf"


def unsafe_reason(path: Path) -> str | None:
    """Why ``path`` (a cache folder or library) must not be trusted; None if it may be.

    Untrusted: a symlink, not owned by the current user, or writable by group or others
    (any of them could plant code that ``dlopen`` runs). Where the platform has no user
    ids (Windows) only the symlink test applies.
    """
    info = os.lstat(path)
    if stat.S_ISLNK(info.st_mode):
        return f"{path} is a symlink"
    return fd_unsafe_reason(info, path)


def fd_unsafe_reason(info: os.stat_result, path: Path) -> str | None:
    """Why the file or folder of status ``info`` (from ``fstat``) must not be trusted."""
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        return f"{path} is owned by uid {info.st_uid}, not by this user ({os.getuid()})"
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"{path} is writable by group or others (mode {stat.S_IMODE(info.st_mode):o})"
    return None


_WARNED: set[str] = set()


def warn_once(key: str, message: str) -> None:
    if key not in _WARNED:
        _WARNED.add(key)
        warnings.warn(message, RuntimeWarning, stacklevel=4)


@functools.cache
def private_dir() -> Path:
    """A fresh 0700 folder for this process's libraries when the cache is not trusted."""
    path = Path(tempfile.mkdtemp(prefix="hocbf-private-"))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


def trusted_folder() -> Path:
    """The cache folder if it is (or can be made) private, else this process's own."""
    folder = cache_dir()
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        reason = unsafe_reason(folder)
    except OSError as err:
        reason = f"{folder} cannot be created ({err})"
    if reason is None:
        return folder
    warn_once(
        str(folder),
        f"not using the compiled-code cache: {reason}; building in a private folder for "
        f"this process instead (make the cache folder yours with mode 0700, or set "
        f"HOCBF_CACHE_DIR)",
    )
    return private_dir()
