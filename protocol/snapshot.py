"""A node's saved state, so that a restarted process resumes where the crashed one was.

The handler (central's Station, a robot's Robot) is a plain object stepped once per tick, so its whole
state is the object itself: it is pickled after a tick whose step changed what it says it must keep
(``snapshot_due``), *before* that tick's replies go out. What central acknowledges is therefore always
on disk first. The file is written beside its final name and renamed over it (atomic on POSIX), with
mode 0600 in the run's folder, which only the run's user can write: loading a pickle runs code, so a
state file is trusted exactly as far as the credentials beside it (docs/security.md). It is not
fsynced: the kernel keeps what a killed process wrote, and the failures modelled are process crashes
(a power cut may lose the last saves; an fsync per save cost 5 ms).
"""
from __future__ import annotations

import os
import pickle
from pathlib import Path


class SnapshotError(Exception):
    """A state file cannot be used: missing, unreadable, or not this node's."""


def save(path: Path, handler) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        pickle.dump(handler, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def load(path: Path, handler_type: type, node_id: int):
    """The handler saved at ``path``, which must be a ``handler_type`` of node ``node_id``."""
    try:
        with open(path, "rb") as f:
            handler = pickle.load(f)
    except FileNotFoundError:
        raise SnapshotError(f"no saved state at {path}") from None
    except Exception as e:  # a torn or foreign file: say so, never half-load it
        raise SnapshotError(f"cannot read the saved state {path}: {e}") from None
    if not isinstance(handler, handler_type) or getattr(handler, "node_id", None) != node_id:
        raise SnapshotError(f"{path} is not the saved state of node {node_id}")
    return handler
