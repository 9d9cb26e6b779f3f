"""Controller rollouts recorded for the dataset."""
