"""Ground truth: motion capture, trajectories and poses to per-frame radar velocity."""
