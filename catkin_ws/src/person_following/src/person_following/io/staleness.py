"""How late a frame is, without trusting that two hosts' clocks agree. No rospy.

A frame stamped on the robot and received on the station has
``delay = arrival (station clock) - stamp (robot clock) = transit + clock offset``.
The offset is unknown (clocks may differ by seconds) but steady, so the
smallest delay of the recent frames is ``fastest transit + offset``, and a
frame's *excess* delay over it is how much later than the fastest recent frame
it arrived, whatever the offset. Frames that a dropped Wi-Fi link held back in
TCP buffers burst in with an excess of about the outage, and are dropped.
"""

from __future__ import annotations

from collections import deque

DEFAULT_WINDOW_FRAMES = 64
"""Recent frames the fastest delay is taken over: counted in frames, not seconds, so an
outage (no frames) does not age the reference out, while a clock stepped by NTP is
forgotten after this many frames (~4 s at 15 Hz)."""


class FrameDelay:
    """Excess delay (s) of each frame over the fastest of the last ``window`` frames."""

    def __init__(self, window: int = DEFAULT_WINDOW_FRAMES) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1 frame, got {window}")
        self._delays_s: deque[float] = deque(maxlen=window)

    def excess_s(self, stamp_s: float, arrival_s: float) -> float | None:
        """``arrival_s - stamp_s`` minus the smallest such delay of the recent frames (>= 0).

        None for an unstamped frame (stamp 0), which cannot be judged.
        """
        if stamp_s <= 0.0:
            return None
        delay_s = arrival_s - stamp_s
        self._delays_s.append(delay_s)
        return delay_s - min(self._delays_s)
