"""The pure core: parameters, kinematics, dynamics, motor model, LP (no rclpy)."""
