"""Batched simulation at 1 kHz physics / 200 Hz control, sensing, and rendering."""
