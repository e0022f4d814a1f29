"""Atomic versions of a dataset folder: staging copy, swap into place, repair after a crash.

A commit never modifies the dataset that users see:

1. the next version is prepared in a sibling staging folder ``.<name>.staging`` (:func:`fork`) that
   shares the committed data, video and episode-metadata files through hard links (a resumed LeRobot
   writer always opens *new* ones, so shared files are never written) and holds its own copy of the
   small files that are rewritten (``info.json``, ``stats.json``, ``tasks.parquet``, card, sidecar);
2. the caller writes the new version there;
3. :func:`swap_in` swaps the staging folder and the dataset folder in one atomic
   ``renameat2(EXCHANGE)`` (Linux >= 3.15; elsewhere two renames, and a crash between them is
   repaired by :func:`recover` on the next start).

So a SIGKILL at any moment leaves either the previous or the next complete version.  One writer
per root: :class:`RootLock`.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import platform
import shutil
from pathlib import Path


def _renameat2_exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    if platform.system() != "Linux":
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, f"renameat2({a}, {b}) failed: {os.strerror(err)}")


def sibling_paths(root: Path) -> tuple[Path, Path, Path]:
    """Staging folder, previous-version folder (non-atomic fallback only), lock file of ``root``."""
    return (root.parent / f".{root.name}.staging", root.parent / f".{root.name}.previous",
            root.parent / f".{root.name}.lock")


def swap_in(staging: Path, root: Path) -> None:
    """Make ``staging`` the dataset at ``root`` atomically; the old version is deleted."""
    if not root.exists():
        os.rename(staging, root)
        return
    if _renameat2_exchange(staging, root):
        shutil.rmtree(staging)  # now the old version
        return
    previous = sibling_paths(root)[1]
    shutil.rmtree(previous, ignore_errors=True)
    os.rename(root, previous)  # a crash right here is repaired by recover()
    os.rename(staging, root)
    shutil.rmtree(previous)


def recover(root: Path) -> None:
    """Repair an interrupted commit and drop a half-written staging folder."""
    staging, previous, _ = sibling_paths(root)
    if not root.exists() and previous.exists():
        os.rename(previous, root)
    shutil.rmtree(previous, ignore_errors=True)
    shutil.rmtree(staging, ignore_errors=True)


def fork(src: Path, dst: Path) -> None:
    """``dst`` = ``src``: data, videos and episode metadata hard-linked (copied across file systems).

    Those files are never rewritten (a resumed LeRobot writer opens new ones); the small files it
    does rewrite in place (``info.json``, ``stats.json``, ``tasks.parquet``, our sidecar, the card)
    are copied.
    """
    for path in sorted(src.rglob("*")):
        rel = path.relative_to(src)
        if rel.parts[0] == "images":  # LeRobot's per-episode PNG scratch (empty once encoded)
            continue
        target = dst / rel
        if path.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        if rel.parts[0] in ("data", "videos") or rel.parts[:2] == ("meta", "episodes"):
            try:
                os.link(path, target)
                continue
            except OSError:
                pass
        shutil.copy2(path, target)


class RootLock:
    """An exclusive lock on a dataset root (two recorders on one root would corrupt it)."""

    def __init__(self, root: Path) -> None:
        self.path = sibling_paths(root)[2]
        self.fd = None

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise RuntimeError(f"another recorder is writing {self.path.parent} (lock {self.path})") from None
        return self

    def __exit__(self, *exc):
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


def write_text_atomic(path: Path, text: str) -> None:
    """``path`` gets ``text`` whole or not at all (a temp file renamed over it)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_json_atomic(path: Path, obj) -> None:
    write_text_atomic(path, json.dumps(obj, indent=1, default=str))
