"""Episode datasets: logs of rollouts written for Foxglove and for training."""
