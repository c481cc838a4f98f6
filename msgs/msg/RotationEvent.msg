# The rotation the whole team gave the box in one step, published by
# box_world on /box_world/rotation; the analyst's input for entropy.

# Episode number and step within the episode, as in BoxState.
uint32 episode
uint32 step
# Rotation of the box caused by the team's pushes in this step, degrees,
# counter-clockwise positive.
float64 rotation_deg
# Box centre position in the world frame when the step ended, metres.
float64 box_x_m
float64 box_y_m
# Number of agents in the team that pushed.
uint32 team_size
