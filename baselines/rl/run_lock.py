"""One writer per run directory: an exclusive lock that a training run holds from start to end.

Two trainings into the same `--out` would otherwise both run to the end and interleave their
files (one run's model.zip under the other's run.json). `RunLock(run_dir)` takes an exclusive
`flock` on `run_dir/.train.lock` before anything in the directory is read or written; a second
run fails at once with `RunDirectoryLockedError`, naming the directory and the holder's pid, and
touches nothing. The kernel releases the lock when its holder dies, however it dies (kill -9
included), so a stale lock file never blocks the next run: only a live holder does.

The lock file is removed when the holder releases the lock. A process that opened the file just
before, and locks the removed file after, would then hold a lock that nobody else sees; so a
lock only counts once the locked file is still the one at the path (same device and inode),
else the taker retries on the new file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import warnings
from pathlib import Path
from types import TracebackType

try:
    import fcntl
except ImportError:  # pragma: no cover  (Windows: no flock; runs there go unlocked, warned)
    fcntl = None  # type: ignore[assignment]

LOCK_FILE = ".train.lock"


class RunDirectoryLockedError(FileExistsError):
    """Another live process is training into the run directory."""


class RunLock:
    """An exclusive lock on a run directory, taken by `acquire` (or `with`), held until
    `release`. `acquire` makes the directory if it does not exist; `release` removes it again
    where this lock made it and nothing else was written into it (a run refused before its first
    file leaves no empty directory behind)."""

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self._fd: int | None = None
        self._made_directory = False

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> RunLock:
        if self._fd is not None:
            return self
        if self.run_dir.exists() and not self.run_dir.is_dir():
            raise FileExistsError(f"out: {self.run_dir} exists and is not a directory")
        self._made_directory = not self.run_dir.exists()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if fcntl is None:  # pragma: no cover
            warnings.warn(
                f"{self.run_dir}: this platform has no flock; nothing stops a second training "
                "from writing into the same run directory",
                stacklevel=2,
            )
            return self
        try:
            self._fd = self._lock()
        except BaseException:
            self._remove_made_directory()
            raise
        # the holder's pid, for the error a second run gets (the lock itself is the flock)
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)
        return self

    def _lock(self) -> int:
        assert fcntl is not None
        while True:
            # (os.open's descriptors are not inherited by spawned or exec'd processes)
            try:
                # O_NOFOLLOW: a planted link at the lock's path must not have its target
                # truncated and overwritten with our pid
                flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
                fd = os.open(self.path, flags, 0o644)
            except FileNotFoundError:  # a holder that made the directory removed it on release
                self.run_dir.mkdir(parents=True, exist_ok=True)
                continue
            except OSError as error:
                if error.errno != errno.ELOOP:
                    raise
                raise OSError(
                    error.errno, f"{self.path} is a symbolic link, not a lock file: remove it"
                ) from None
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                os.close(fd)
                raise OSError(errno.EINVAL, f"{self.path} is not a regular file: remove it")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                holder = _read_pid(fd)
                os.close(fd)
                if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise RunDirectoryLockedError(
                        f"{self.run_dir} is in use: another training (pid {holder or 'unknown'}) "
                        f"is writing to it (it holds {self.path}); wait for it to end, or "
                        "choose another --out"
                    ) from None
                raise OSError(
                    error.errno, f"cannot lock the run directory {self.run_dir} ({error.strerror})"
                ) from error
            if _same_file(fd, self.path):
                return fd
            os.close(fd)  # the holder we waited on removed the file: lock the new one

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            if _same_file(self._fd, self.path):
                self.path.unlink(missing_ok=True)  # (while still held: see the module notes)
        finally:
            os.close(self._fd)  # releases the flock
            self._fd = None
        self._remove_made_directory()

    def _remove_made_directory(self) -> None:
        if self._made_directory:
            with contextlib.suppress(OSError):  # (only if empty: what the run wrote stays)
                self.run_dir.rmdir()

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.release()


def _same_file(fd: int, path: Path) -> bool:
    try:
        at_path = os.stat(path)
    except FileNotFoundError:
        return False
    opened = os.fstat(fd)
    return (at_path.st_dev, at_path.st_ino) == (opened.st_dev, opened.st_ino)


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


__all__ = ["LOCK_FILE", "RunDirectoryLockedError", "RunLock"]
