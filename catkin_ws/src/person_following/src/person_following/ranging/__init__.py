"""Ranging: the distance to a person from one monocular frame (Eq. 4/5, the silhouette width)."""
