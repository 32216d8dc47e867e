"""Markerless real-time upper-body motion capture from one stereo camera."""
