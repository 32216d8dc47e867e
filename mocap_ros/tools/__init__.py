"""Command-line tools: graph orchestration, synthesis, evaluation, benchmark, calibration."""
