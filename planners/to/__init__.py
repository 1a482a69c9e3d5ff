"""Trajectory optimization of the wheeled-legged robot (thesis §2.2), TOWR-style:
`variables`, `constraints`, `costs`, `formulation`, `initialization`, `solver`, `feasibility`."""
