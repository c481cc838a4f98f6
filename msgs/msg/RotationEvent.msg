# What the team's pushes did to the box in one step, published by box_world on
# /box_world/rotation once per step; the analyst's input for the action maps
# and the rotation threshold.

# Episode number, as in BoxState.
uint32 episode
# The step's index within the episode: the push answered the BoxState with
# this step number (0 = the push from the initial state).
uint32 step
# Rotation the team's summed pushes give the box, degrees, counter-clockwise
# positive (applied unless the move collided).
float64 rotation_deg
# Box pose in the world frame where the team pushed from (before the step):
# centre, metres, and heading, degrees in [0, 360).
float64 box_x_m
float64 box_y_m
float64 heading_deg
# True when the move would have hit the obstacle or a wall and was rejected
# (the box stayed where it was).
bool collided
# Number of agents in the team.
uint32 team_size
# Number of agents whose choice arrived in time and pushed (the others
# counted as not pushing; see /box_world/diagnostics).
uint32 pushing_agents
