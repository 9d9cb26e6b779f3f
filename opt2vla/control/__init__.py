"""Force-conditioned whole-body control: TO references at control rate, observations, rewards, randomization."""
