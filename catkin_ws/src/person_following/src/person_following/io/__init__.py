"""Frames in and out: decoding, the camera source and node, bag reading, staleness."""
