"""Controllers: feedback MPC, whole-body control and the expert pipeline (TO -> IK -> MPC -> WBC).

Depends on `wl_envs` and `planners`. Empty until the WBC issue.
"""
