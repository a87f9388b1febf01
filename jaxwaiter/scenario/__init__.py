"""Scenarios: file format, validation, built-in tasks, inverse kinematics of start and goal."""
