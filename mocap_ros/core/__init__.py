"""Pure algorithms on numpy arrays: no rclpy import anywhere below this package."""
