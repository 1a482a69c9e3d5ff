"""Reinforcement learning on the env's own reward (issue 20, item 3): PPO from Stable-Baselines3."""
