"""Learned controllers (PPO, imitation of the MPC) and simple baselines."""
