"""Shared constants and array types for the GaitNet packages (no rclpy)."""
