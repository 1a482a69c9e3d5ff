"""Baselines and the benchmark runner: WBC-only, learned warm-start, learned reference, RL.

Empty until the WBC issue.
"""
