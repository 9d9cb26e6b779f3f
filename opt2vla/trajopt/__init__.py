"""Whole-body trajectory optimization of the G1 with Crocoddyl: per-skill phase plans under prescribed contact
forces, solved with box-constrained FDDP, validated, and collected into the reference library."""
