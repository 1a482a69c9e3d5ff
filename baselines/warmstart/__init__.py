"""Learned warm-starts for the trajectory optimization (thesis §4.2; Lembono et al. 2020,
"memory of motion"): scenario families with randomized parameters, a dataset of TO solutions,
a torch model mapping parameters to the decision vector, its evaluation against the heuristic
initialization and nearest-neighbour lookup, and the learned reference tracked without a solve."""
