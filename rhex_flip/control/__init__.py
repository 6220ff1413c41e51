"""Controller cores behind the on-robot nodes (no rclpy)."""
