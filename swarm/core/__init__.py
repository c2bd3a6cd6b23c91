"""Lowest layer: the occupancy grid, map readers, obstacle rectangles and input errors (numpy,
scipy, PIL; no transport, physics or plotting)."""
