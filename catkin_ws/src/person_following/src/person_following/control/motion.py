"""People's motion in the robot's frame, with the robot's own motion taken out."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Collection

from person_following.control.safety import STANDING_MPS, Obstacle, SafetyConfig, arc

Sighting = tuple[float, float, float, bool]  # stamp s, x m, y m (local frame), cut at a side


class PeopleMotion:
    """Every track's velocity in the robot's frame, with the robot's own motion taken out.

    update() once per frame with every visible person (track id, forward m, left m) and
    the robot's speeds since the previous frame. The robot's pose is dead-reckoned in a
    local frame, each sighting is put into that frame (where a standing person stands
    still), and a person's velocity is the least-squares slope of their sightings over
    the last velocity_window_s, turned back into the robot's current frame. Only ids
    seen in the latest frame are kept, each with a bounded history.
    """

    MAX_SAMPLES = 32
    MAX_GHOSTS = 16  # people kept in all (seen plus remembered)

    def __init__(self, cfg: SafetyConfig | None = None) -> None:
        self.cfg = cfg or SafetyConfig()
        self.reset()

    def reset(self) -> None:
        self._pose = (0.0, 0.0, 0.0)  # x, y, yaw of the robot in the local frame
        self._stamp_s = math.nan
        self._seen: dict[int, deque[Sighting]] = {}
        # track id -> (stamp s, vx, vy m/s local): the newest velocity measured in full view
        self._measured: dict[int, tuple[float, float, float]] = {}

    def update(
        self,
        stamp_s: float,
        people: list[tuple[int, float, float]],
        linear_mps: float,
        angular_rps: float,
        at_side: Collection[int] = (),
    ) -> list[Obstacle]:
        """Obstacles for ``people`` [(track_id, forward_m, lateral_m)] seen at ``stamp_s``
        (s) after the robot drove at (linear_mps, angular_rps) since the last frame.

        at_side: track ids whose box is cut by the image's left or right side. Someone
        stepping in from outside the view shows there first, and their cut box grows
        and shifts as they come in: its positions give no velocity (woman_red crossing
        read as coming at the robot at 2 m/s with hardly any sideways motion, so outside
        the path throughout). Such a sighting is kept for where they are, never for how
        they move: their velocity is the one measured in full view (the newest, up to
        memory_s old: someone seen walking out is still walking out), and without one
        they count as just seen (assumed to step into the path)."""
        dt = stamp_s - self._stamp_s if math.isfinite(self._stamp_s) else 0.0
        if not 0.0 <= dt <= 2.0 * self.cfg.velocity_window_s:
            self.reset()  # a gap or a stamp going back: old sightings say nothing now
            dt = 0.0
        self._stamp_s = stamp_s
        if dt > 0 and math.isfinite(linear_mps) and math.isfinite(angular_rps):
            x, y, yaw = self._pose
            ax, ay, ayaw = arc(linear_mps, angular_rps, dt)
            c, s = math.cos(yaw), math.sin(yaw)
            self._pose = (x + c * ax - s * ay, y + s * ax + c * ay, yaw + ayaw)
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        seen: dict[int, deque[Sighting]] = {}
        out = []
        for track_id, forward_m, lateral_m in people:
            if not (math.isfinite(forward_m) and math.isfinite(lateral_m)):
                continue
            history = self._seen.get(track_id, deque(maxlen=self.MAX_SAMPLES))
            cut = track_id in at_side
            history.append(
                (
                    stamp_s,
                    x + c * forward_m - s * lateral_m,
                    y + s * forward_m + c * lateral_m,
                    cut,
                )
            )
            while history[0][0] < stamp_s - self.cfg.velocity_window_s:
                history.popleft()
            if track_id >= 0:
                seen[track_id] = history
            out.append(self._obstacle(history, stamp_s, track_id))
        # Someone last seen near who is not seen now may still be there: the detector
        # misses people closer than ~0.7 m (cut by the frame). They stay obstacles, moved
        # on at their last velocity, for memory_s.
        for track_id, history in self._seen.items():
            if track_id in seen or len(seen) >= self.MAX_GHOSTS:
                continue
            ghost = self._obstacle(history, stamp_s, track_id)
            unseen_s = stamp_s - history[-1][0]
            # Nearer than the detector sees, their absence is no evidence that they left:
            # they are kept longer (still bounded) than someone the camera could see.
            # Only someone measured standing there: a walker is predicted on, and someone
            # seen too briefly to tell is kept the short time only.
            standing = ghost.moving_known and (
                math.hypot(ghost.forward_mps, ghost.lateral_mps) < STANDING_MPS
            )
            blind = standing and ghost.range_m <= self.cfg.blind_range_m
            if unseen_s > (self.cfg.blind_memory_s if blind else self.cfg.memory_s):
                continue
            # Lost from view while near: most likely nearer still (too near to detect),
            # not gone away; a receding estimate there is a distance that saturated.
            if ghost.forward_mps > 0:
                seen_last = self._obstacle(history, history[-1][0], track_id)
                ghost = Obstacle(
                    min(ghost.forward_m, seen_last.forward_m),
                    ghost.lateral_m,
                    0.0,
                    ghost.lateral_mps,
                    ghost.moving_known,
                )
            if ghost.range_m <= self.cfg.memory_range_m:
                seen[track_id] = history
                out.append(ghost)
        self._seen = seen
        self._measured = {k: v for k, v in self._measured.items() if k in seen}
        return out

    def _obstacle(self, history: deque[Sighting], stamp_s: float, track_id: int) -> Obstacle:
        """The person of ``history`` at ``stamp_s`` in the robot's current frame."""
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        t_last, px, py, _ = history[-1]
        v = self._velocity(history)
        if v is not None and track_id >= 0:
            self._measured[track_id] = (t_last, *v)
        elif v is None and track_id in self._measured:
            t_v, vx, vy = self._measured[track_id]
            if stamp_s - t_v <= self.cfg.memory_s:
                v = (vx, vy)
        if v is not None:
            px, py = px + v[0] * (stamp_s - t_last), py + v[1] * (stamp_s - t_last)
        dx, dy = px - x, py - y
        forward, lateral = c * dx + s * dy, -s * dx + c * dy
        if v is None:
            return Obstacle(forward, lateral, moving_known=False)
        return Obstacle(forward, lateral, c * v[0] + s * v[1], -s * v[0] + c * v[1])

    def _velocity(self, history: deque[Sighting]) -> tuple[float, float] | None:
        """(vx, vy) m/s in the local frame from the sightings in full view (not cut by the
        image's side); None until there is enough to say."""
        history = [h for h in history if not h[3]]
        n = len(history)
        if n < 3 or history[-1][0] - history[0][0] < self.cfg.velocity_window_s / 2:
            return None
        t_mean = sum(h[0] for h in history) / n
        stt = sum((h[0] - t_mean) ** 2 for h in history)
        if stt <= 0:
            return None
        vs = []
        for axis in (1, 2):
            mean = sum(h[axis] for h in history) / n
            vs.append(sum((h[0] - t_mean) * (h[axis] - mean) for h in history) / stt)
        speed = math.hypot(*vs)
        cap = self.cfg.max_person_speed_mps
        scale = cap / speed if speed > cap else 1.0
        return vs[0] * scale, vs[1] * scale
