"""pirlhfi.train: environment, reward, DDPG, baselines, evaluation and report.

Importing it registers the gymnasium environment ``pirlhfi/HfiAmplitude-v0``: ``gym.make`` gives
the single-motor env, ``gym.make_vec(..., vectorization_mode="vector_entry_point")`` the
natively vectorized one (train/env.py).
"""

import gymnasium

gymnasium.register(
    id="pirlhfi/HfiAmplitude-v0",
    entry_point="pirlhfi.train.env:HfiAmplitudeEnv",
    vector_entry_point="pirlhfi.train.env:HfiAmplitudeVecEnv",
)
