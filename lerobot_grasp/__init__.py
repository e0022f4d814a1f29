"""lerobot_grasp."""
