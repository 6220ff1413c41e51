"""Thin rclpy shells over the core: one executable per file."""
