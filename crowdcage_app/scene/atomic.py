"""Atomic file writes: a crash, a full disk or an exception never leaves a broken file.

The data go to a temporary file in the target's folder, are flushed and fsynced, and
the temporary file is renamed over the target.  On any failure the temporary file is
removed and a file already at the target is left as it was.  A save killed mid-write
cannot remove its temporary file; the next save of the same target removes those
older than :data:`STALE_SECONDS` (a younger one may be another process's save).

A writer of a large file may call :func:`start_writeback` after each large piece, so
that the disk is busy with what is written while the next piece is prepared and the
fsync at the end has less left to wait for.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path
from typing import BinaryIO, Callable

from .model import SceneError

#: A temporary file of a save this old was left by a save that was killed.
STALE_SECONDS = 600.0
#: ``sync_file_range(2)``: start writing out dirty pages, do not wait for them.
_SYNC_FILE_RANGE_WRITE = 2


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], None],
                 error: type[SceneError] = SceneError) -> None:
    """Call ``write(fh)`` on a temporary binary file and move it to ``path``.

    Raises
    ------
    error
        The file cannot be written (folder missing or read-only, ``path`` is a folder,
        disk full); the message is one line naming ``path``.  Any other exception
        from ``write`` propagates unchanged, after the clean-up.
    """
    target = Path(path)
    if target.is_dir():
        raise error(f"cannot write {target}: it is a folder")
    folder = target.parent
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise error(f"cannot write {target}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates the file private (0600); give it the mode a plain open would.
        os.chmod(tmp_name, _mode_for(target))
        os.replace(tmp_name, target)
    except BaseException as exc:
        try:
            os.unlink(tmp_name)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise error(f"cannot write {target}: {exc.strerror or exc}") from None
        raise
    _fsync_folder(folder)
    _remove_stale(folder, target)


def start_writeback(fh: BinaryIO) -> None:
    """Have the kernel start writing ``fh``'s data to the disk now, without waiting.

    Linux ``sync_file_range(fd, 0, 0, SYNC_FILE_RANGE_WRITE)`` on what was written so
    far (bytes still in ``fh``'s buffer follow with the next call or the fsync); a hint,
    so nothing happens elsewhere, on a file object without a descriptor, or when the
    call fails.  It does not make anything durable: :func:`atomic_write` still fsyncs.
    """
    call = _sync_file_range()
    if call is None:
        return
    try:
        fd = fh.fileno()
    except (AttributeError, OSError, ValueError):    # io.BytesIO, a closed file
        return
    call(fd, 0, 0, _SYNC_FILE_RANGE_WRITE)           # -1 and errno on failure: ignored


@lru_cache(maxsize=1)
def _sync_file_range() -> Callable[[int, int, int, int], int] | None:
    """libc's ``sync_file_range`` on Linux, else None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        call = ctypes.CDLL(None, use_errno=True).sync_file_range
    except (OSError, AttributeError):
        return None
    call.argtypes = [ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint]
    call.restype = ctypes.c_int
    return call


def _remove_stale(folder: Path, target: Path) -> None:
    """Remove the temporary files that killed saves of ``target`` left (best effort)."""
    now = time.time()
    for leftover in folder.glob(f".{glob.escape(target.name)}.*.tmp"):
        try:
            if now - leftover.stat().st_mtime > STALE_SECONDS:
                leftover.unlink()
        except OSError:
            pass


def _mode_for(target: Path) -> int:
    """The existing file's permissions, else ``0666`` minus the umask."""
    try:
        return target.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _fsync_folder(folder: Path) -> None:
    """Make the rename durable; best effort, some file systems refuse folder fsync."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
