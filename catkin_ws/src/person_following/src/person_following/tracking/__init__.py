"""Tracking: who is who across frames, and which one of them is the target."""
