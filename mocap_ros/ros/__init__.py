"""rclpy helpers shared by the nodes and tools (messages, QoS, parameters, running)."""
