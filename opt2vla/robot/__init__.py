"""The Unitree G1: one model for MuJoCo and Pinocchio."""
