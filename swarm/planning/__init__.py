"""Path planning: Theta* on an inflated occupancy grid (numba)."""
