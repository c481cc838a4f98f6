# The box world's state after one step, published by box_world on
# /box_world/state. It is what every agent observes before choosing where to
# push next (Ji & Jin 2024).

# Episode number, as counted by box_world.
uint32 episode
# Step within the episode at which this state holds (0 = the initial state,
# before any push).
uint32 step

# The agents' observation vector (dimensionless):
#   state[0..7] = s1..s8: 1.0 if the obstacle or a wall reaches into that one
#                 of the 8 cells of the 3x3 grid around the box (box frame,
#                 counter-clockwise from +x), else 0.0;
#   state[8]    = s9: the box heading scaled linearly from 0..360 deg to -1..1.
float64[9] state

# Box pose in the world frame.
# Position of the box centre, metres.
float64 x_m
float64 y_m
# Box heading, degrees in [0, 360), counter-clockwise from the world x axis.
float64 heading_deg

# Team reward earned by the step that led to this state (dimensionless).
float64 reward
# True when the episode has ended (goal reached or step limit; a colliding
# move is rejected, it does not end the episode).
bool done
# True when the episode ended with the box at the goal.
bool success
