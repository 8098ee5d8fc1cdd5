"""Runs that tie the simulator, the ground station and the recorder together (demo, check)."""
