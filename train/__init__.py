"""pirlhfi.train: environment, reward, DDPG, baselines, evaluation and report."""
