"""The VLA planner (stage 5): frozen encoders, cached features, and a LeRobot policy around GR00T's
flow-matching action model."""
