"""Imitation of the expert (issue 20, item 2): behaviour cloning (`bc`) and DAgger (`dagger`),
written in torch (the `imitation` package pins gymnasium 0.29 and SB3 2.2, older than this
project's).

Status, measured (not yet on the table): in the env's torque mode (400 Hz, the expert's own
actions) neither drives. Behaviour cloning on 8 expert Drive episodes (5,760 steps, 2 x 256 ELU,
40 epochs, 13 s) brings the held-out loss from 0.040 to 6.0e-4 (RMS 0.024 of the torque range),
and the robot still falls within 0.35 s on new seeds; three DAgger rounds (beta 0.5, 0.2, 0, four
episodes each) fall too, and executing the expert's action on half the steps already falls.
Why, as far as measured: fit on 7 of those episodes, the network's per-joint RMS error on the
8th (0.012-0.056 of the torque range) is as large as the expert's own spread of actions over an
episode (0.014-0.090): the torques are high-gain feedback on millimetre deviations, and 7 initial
states do not teach it. More and broader data (noise and push conditions, many DAgger rounds) and
the pd action mode (50 Hz joint targets and wheel speeds, which needs labels the torque expert does
not give) are the open ways forward.
"""
