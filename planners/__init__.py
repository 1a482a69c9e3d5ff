"""Planners: trajectory optimization (casadi + IPOPT), gait initialization and inverse kinematics.

Depends on `wl_envs` only. The TO arrives with the trajectory-optimization issue; until then the
envs track `wl_envs.reference.kinematic_reference` (``source: "kinematic"``).
"""
