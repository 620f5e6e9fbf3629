"""Pieces every learner shares: networks, replay buffer, checkpoints, episode records and seeds,
evaluation."""
