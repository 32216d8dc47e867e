"""Synthetic stereo scenes with ground truth: renderer, placement, gestures, mocap retarget."""
