"""Learning baselines: stable-baselines3 DQN and PPO, sb3-contrib MaskablePPO, acting through
:class:`~agents.rl.agent.RLAgent`; their shipped models live in ``agents/rl/models/``."""
