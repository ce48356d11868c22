"""A point's status file (status.json): read it, write it atomically, and its effective state
(a running point whose heartbeat went stale was interrupted). No run machinery: the table and
the workspace read statuses without importing the runner."""
from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

from .spec import STALE_S


def _write_json(path: Path, obj):
    tmp = path.with_name(path.name + f".tmp{os.getpid()}.{threading.get_ident()}")
    tmp.write_text(json.dumps(obj, indent=1, default=float))
    os.replace(tmp, path)


def read_status(pdir: Path) -> dict:
    try:
        return json.loads((Path(pdir) / "status.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {"state": "left"}


def effective_state(status: dict, now: float | None = None) -> str:
    """done, failed, running (heartbeat fresh), interrupted (a dead worker's run) or left."""
    s = status.get("state", "left")
    if s == "running" and (now or time.time()) - status.get("heartbeat", 0) > STALE_S:
        return "interrupted"
    return s
