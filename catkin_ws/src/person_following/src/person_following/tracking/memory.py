"""The target's looks kept in a file, so a restarted node goes on with the same person.

A follower that crashes, is restarted by systemd, or re-executes itself after a roscore
restart would otherwise start idle and lock on whoever stands in the middle of the image:
after a crash in a crowd, that may be someone else. The node writes what it knows of its
target (TargetSelector.memory(): her looks) while it has one, and a new run that finds a
recent file starts "lost" with those looks: it re-acquires her by appearance, as after an
occlusion, and locks on nobody else. ``~release`` forgets her, file included, and so does
a clean shutdown (Ctrl-C, systemd's stop): a node started by hand starts afresh.

Plain numpy; the file is written atomically (a temporary file, then a rename), so a kill
in the middle of a write leaves the last good one.
"""

from __future__ import annotations

import os
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = 1


@dataclass(frozen=True)
class TargetMemory:
    """The target's looks: her first view and the others learned (appearance.py)."""

    model: np.ndarray
    other_views: tuple[np.ndarray, ...] = ()


def save(path: Path, memory: TargetMemory, wall_s: float) -> None:
    """Writes ``memory`` as of ``wall_s`` (time.time()); raises OSError if it cannot."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(
            f,
            format=np.int64(FORMAT),
            saved_s=np.float64(wall_s),
            model=memory.model,
            views=np.stack(memory.other_views) if memory.other_views else np.zeros((0,)),
        )
    os.replace(tmp, path)


def forget(path: Path) -> None:
    """Removes the file (no error if there is none)."""
    path.unlink(missing_ok=True)


def load(path: Path, max_age_s: float, wall_s: float) -> tuple[TargetMemory | None, str]:
    """The memory in ``path`` if it is at most ``max_age_s`` old at ``wall_s``, else None;
    with a line that says which and why (a missing, stale or unreadable file is no error)."""
    if not path.is_file():
        return None, "no target remembered"
    try:
        with zipfile.ZipFile(path):
            pass  # an .npz is a zip: anything else is not ours
        with np.load(path, allow_pickle=False) as data:
            if int(data["format"]) != FORMAT:
                return None, f"{path}: format {int(data['format'])}, not {FORMAT}: ignored"
            saved_s = float(data["saved_s"])
            model = np.asarray(data["model"], np.float32)
            views = np.asarray(data["views"], np.float32)
    except (OSError, EOFError, KeyError, ValueError, TypeError, zipfile.BadZipFile) as exc:
        return None, f"{path} unreadable ({exc}): ignored"
    age_s = wall_s - saved_s
    if not (np.all(np.isfinite(model)) and np.all(np.isfinite(views))) or model.ndim < 1:
        return None, f"{path} holds no valid looks: ignored"
    if not 0.0 <= age_s <= max_age_s:
        return None, f"the target remembered {age_s:.0f} s ago is older than {max_age_s:g} s"
    other = tuple(views) if views.ndim == model.ndim + 1 else ()
    if any(v.shape != model.shape for v in other):
        return None, f"{path} holds views of different shapes: ignored"
    return TargetMemory(model, other), f"the target remembered {age_s:.1f} s ago"


class Keeper:
    """Keeps the file up to date with the node's target, at most once per ``every_s``.

    ``update`` takes the selector's memory() after each frame: a target is written when
    due, no target removes the file at once (``~release``, or never locked). ``close`` at
    a clean shutdown removes it for good: only a run that ended without one (a crash, a
    kill, a re-execution for a new master) hands its target on."""

    def __init__(self, path: Path, every_s: float = 1.0) -> None:
        self.path = path
        self.every_s = every_s
        self._saved_s = -float("inf")  # monotonic time of the last write
        self._on_disk = path.is_file()
        self._closed = False
        self._lock = threading.Lock()  # close() comes from the shutdown hook's thread

    def update(self, memory: TargetMemory | None, now_s: float, wall_s: float) -> str:
        """ "" or the reason the file could not be written or removed."""
        with self._lock:
            if self._closed:
                return ""
            try:
                if memory is None:
                    if self._on_disk:
                        forget(self.path)
                        self._on_disk = False
                elif now_s - self._saved_s >= self.every_s:
                    self._saved_s = now_s
                    save(self.path, memory, wall_s)
                    self._on_disk = True
            except OSError as exc:
                return f"cannot keep the target's looks in {self.path}: {exc}"
            return ""

    def close(self) -> None:
        """A clean end: the next run starts afresh."""
        with self._lock:
            self._closed = True
            try:
                forget(self.path)
            except OSError:
                pass  # nothing more to do at shutdown
