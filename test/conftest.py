"""Shared test set-up: each pytest run on its own ROS domain, localhost only."""
import os

# Before any rclpy import: isolate this run's DDS traffic from other runs.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
