"""Imitation of the expert (issue 20, item 2): behaviour cloning (`bc`) and DAgger (`dagger`),
written in torch (the `imitation` package pins gymnasium 0.29 and SB3 2.2, older than this
project's), and the expert as a teacher in the pd action mode (`teacher`).

What made it drive, measured (`benchmarks/imitation_training.py`, `results/imitation_training.json`):

- **The pd action mode.** The expert's 400 Hz torques are high-gain feedback on millimetre
  deviations; `teacher.PdTeacher` turns each of its answers into the 50 Hz joint targets and
  wheel speeds that deliver them through the env's PD drives, and tracks as the expert does
  (Drive 2.0 mm, TrotForward 4.7-5.1 mm, Gap 22 mm on seeds 0-1; the expert: 2.1, 6.8, 17 mm).
- **Demonstrations pushed off their path** (DART, Laskey et al. 2017): recorded with Gaussian
  noise of 0.05 on the applied actions, the labels being the teacher's own. Without it, BC on
  20 clean teacher episodes of Drive fell within 0.6 s on every new seed (held-out loss 4.5e-4:
  it fits the path and has never seen a correction); with it (40 episodes), BC completes Drive
  and TrotForward on 5 of 5 new starts.
- **DAgger** then labels the learner's own states: on PaceForward and the Gap, BC fell in 5 and
  10 of 10 first-round episodes, and in 0 of 10 after one round.

The same recipe in the torque mode (the expert's own torques, DART 0.05, 40 episodes): Drive
completes 5 of 5 new starts (8.8 mm), TrotForward falls on 5 of 5 (the first at 0.94 s).
"""
