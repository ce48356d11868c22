"""The writer lock of a run file: ``RUN.h5.lock`` beside it while one process writes it, and the
errors a run file raises (docs/output.md §Writer lock).

A lock names its writer (host, pid, the process's start time, since when, the command); a
second writer is refused with that name. A lock is stale, and is replaced with a note, when its
process no longer runs on this host: it exited, its pid now belongs to another process, or it
is a zombie (killed but not yet reaped by its parent: it holds no file open any more).
"""
from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path

__all__ = ["RunFileError", "RunLocked", "WriterLock", "lock_path"]


class RunFileError(ValueError):
    """A path that is not a complete, readable warpfilm run file; the message is one line
    naming the path and what is wrong with it."""


class RunLocked(RunFileError):
    """Another live process writes the run file (its ``RUN.h5.lock`` names host and pid)."""


def _proc_stat(pid: int):
    """The fields of ``/proc/PID/stat`` after the command name (Linux), or None when unknown."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _proc_start(pid: int):
    """Start time of process ``pid`` (clock ticks since boot, Linux), or None when unknown."""
    st = _proc_stat(pid)
    try:
        return int(st[19]) if st else None
    except (ValueError, IndexError):
        return None


def _is_zombie(pid: int) -> bool:
    """True for a process that has exited but is not yet reaped (state Z or X): it runs no code."""
    st = _proc_stat(pid)
    return bool(st) and st[0] in ("Z", "X")


def lock_path(path) -> Path:
    """The writer lock beside a run file: ``RUN.h5.lock``."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


class WriterLock:
    """``RUN.h5.lock`` beside a run file while a process writes it (``run``, ``resume``): JSON
    with host, pid, the process's start time, since when and the command. Taking it refuses a
    file that another live process writes, naming that process; a lock whose process no longer
    runs on this host (a killed writer) is stale and is replaced, with a note. A lock from
    another host cannot be checked: delete the ``.lock`` file once that writer is gone."""

    def __init__(self, path):
        self.run_path = Path(path)
        self.path = lock_path(path)
        self.held = False
        self.note = None

    def _mine(self) -> dict:
        return {"host": socket.gethostname(), "pid": os.getpid(), "start": _proc_start(os.getpid()),
                "since": time.strftime("%Y-%m-%d %H:%M:%S"), "command": " ".join(sys.argv)}

    def _read(self):
        try:
            return json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return {}

    def _stale(self, other: dict) -> str | None:
        """Why the lock ``other`` is stale, or None while its writer may still run."""
        if not other:  # unreadable: being written this instant, or left damaged long ago
            age = time.time() - self.path.stat().st_mtime if self.path.exists() else 0.0
            return "an unreadable lock file older than 10 s" if age > 10.0 else None
        if other.get("host") != socket.gethostname():
            return None
        pid = int(other.get("pid", -1))
        if pid == os.getpid():
            return None
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return f"pid {pid} on {other['host']} no longer runs (a killed or crashed writer)"
        except PermissionError:
            pass
        if _is_zombie(pid):
            return f"pid {pid} on {other['host']} was killed and has not been reaped (a zombie: the writer is gone)"
        start = other.get("start")
        now = _proc_start(pid)
        if start is not None and now is not None and now != start:
            return f"pid {pid} on {other['host']} is now another process (the writer is gone)"
        return None

    def acquire(self):
        for _ in range(5):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                other = self._read()
                if other is None:
                    continue  # released meanwhile
                why = self._stale(other)
                if why is None:
                    who = (f"pid {other.get('pid')} on host {other.get('host')} (since {other.get('since')}: "
                           f"{other.get('command', '?')})" if other else "a process that is creating its lock now")
                    raise RunLocked(f"{self.run_path} is being written by {who}; wait for it to finish, stop it "
                                    f"(SIGTERM writes a checkpoint), or, if that process is gone, delete {self.path}")
                self.note = f"removed the stale writer lock {self.path}: {why}"
                try:
                    self.path.unlink()
                except FileNotFoundError:
                    pass
                continue
            with os.fdopen(fd, "w") as fh:
                json.dump(self._mine(), fh)
            self.held = True
            return self
        raise RunLocked(f"{self.run_path}: could not take the writer lock {self.path} (other writers keep taking it)")

    def release(self):
        if not self.held:
            return
        self.held = False
        other = self._read()
        if other and other.get("pid") == os.getpid() and other.get("host") == socket.gethostname():
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
