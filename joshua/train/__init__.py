"""Training: `trainer.run_training(config)` dispatches on ai.training.backend (mjx: PPO on MJX)."""
