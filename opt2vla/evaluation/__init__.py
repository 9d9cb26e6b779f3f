"""Evaluation: force tracking of the controllers, and (later) the paper's closed-loop VLA protocol."""
