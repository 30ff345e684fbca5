"""The page's requests, parsed and checked before anything acts on them (ROS-free).

One JSON object per WebSocket text message, ``{"type": ..., ...}``:

* ``{"type": "drive", "linear": a, "angular": b}``: held keys as axes in [-1, 1]
  (forward and left positive), repeated while held; 0, 0 when released;
* ``{"type": "estop"}``, ``{"type": "resume"}``: engage / release the latched stop;
* ``{"type": "mode", "mode": "follow" | "manual"}``;
* ``{"type": "click", "x": px, "y": px}``: a click on the video, in image pixels;
* ``{"type": "select", "id": n}``, ``{"type": "release"}``: whom to follow.

Anything else raises RequestError with an HTTP-like status and changes nothing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from robot_common import checks

MAX_REQUEST_BYTES = 512
MODES = ("follow", "manual")


class RequestError(ValueError):
    """A malformed or refused request; ``status`` is the HTTP-like code sent back."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Request:
    kind: str
    linear: float = 0.0
    angular: float = 0.0
    mode: str = ""
    x_px: float = 0.0
    y_px: float = 0.0
    track_id: int = -1


def _number(obj: dict, key: str, low: float, high: float) -> float:
    return checks.number(repr(key), obj.get(key), low, high, RequestError)


def parse(text: str | bytes) -> Request:
    """One page message -> Request; RequestError (status 400) if it is malformed."""
    if len(text) > MAX_REQUEST_BYTES:
        raise RequestError("request too long", 413)
    try:
        obj = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise RequestError("not JSON") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("type"), str):
        raise RequestError('expected an object with a "type"')
    kind = obj["type"]
    if kind == "drive":
        return Request(
            kind, linear=_number(obj, "linear", -1, 1), angular=_number(obj, "angular", -1, 1)
        )
    if kind in ("estop", "resume", "release"):
        return Request(kind)
    if kind == "mode":
        if obj.get("mode") not in MODES:
            raise RequestError(f"mode must be one of {', '.join(MODES)}")
        return Request(kind, mode=obj["mode"])
    if kind == "click":
        return Request(kind, x_px=_number(obj, "x", 0, 10_000), y_px=_number(obj, "y", 0, 10_000))
    if kind == "select":
        track_id = obj.get("id")
        if isinstance(track_id, bool) or not isinstance(track_id, int) or track_id < 0:
            raise RequestError("'id' must be a track id (integer >= 0)")
        return Request(kind, track_id=track_id)
    raise RequestError(f"unknown request type {kind!r}")


def pick_track(people: list[dict], x_px: float, y_px: float) -> int | None:
    """The id of the tracked person whose box (``box`` tlwh, px) holds the point; the
    smallest such box when they overlap (the nearer-looking one is usually drawn over)."""
    best: tuple[float, int] | None = None
    for person in people:
        track_id = person.get("track_id")
        box = person.get("box")
        if not isinstance(track_id, int) or not isinstance(box, list) or len(box) != 4:
            continue
        left, top, width, height = (float(v) for v in box)
        if left <= x_px <= left + width and top <= y_px <= top + height:
            area = width * height
            if best is None or area < best[0]:
                best = (area, track_id)
    return None if best is None else best[1]
