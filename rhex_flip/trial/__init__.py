"""Flip-trial recording and reporting: BagRecorder (rclpy -> rosbag2 MCAP), bag reading, report figures."""
