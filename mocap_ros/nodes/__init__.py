"""Thin rclpy nodes: parameters, subscriptions, publishing; the math lives in core."""
