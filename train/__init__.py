"""pirlhfi.train: environment, reward, DDPG, baselines, evaluation and report.

What a user imports: ``env`` (HfiAmplitudeVecEnv, EnvConfig), ``reward`` (RewardPars),
``ddpg`` (train) and ``ddpg_config`` (DDPGConfig), ``baselines`` (Policy, train_policy),
``training_set`` (the training distribution), ``evaluate`` and ``suite`` (run_suite), ``report``, ``actor_io`` (actor files),
``calibration`` (record_states); ``bench`` measures speed.

Importing it registers the gymnasium environment ``pirlhfi/HfiAmplitude-v0``: ``gym.make`` gives
the single-motor env, ``gym.make_vec(..., vectorization_mode="vector_entry_point")`` the
natively vectorized one (train/env.py).
"""

import gymnasium

__all__ = ["actor_io", "baselines", "bench", "calibration", "ddpg", "ddpg_config", "env"]
__all__ += ["evaluate", "report", "reward", "suite", "training_set"]

gymnasium.register(
    id="pirlhfi/HfiAmplitude-v0",
    entry_point="pirlhfi.train.env:HfiAmplitudeEnv",
    vector_entry_point="pirlhfi.train.env:HfiAmplitudeVecEnv",
)
