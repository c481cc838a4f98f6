# One agent's decision for one step, published on the agent's own debug
# topic /team/agent_<id>/decision when its parameter publish_decisions is
# true, so one agent can be watched or recorded while the team runs.

# The agent's id within the team.
uint32 agent_id
# Episode and step of the BoxState decided on.
uint32 episode
uint32 step
# The agent's Q-values for regions 1..6 in that state (dimensionless).
float64[6] q_values
# The region chosen, 1..6 (PushChoice.REGION_1..REGION_6).
uint8 region
# True when the region was drawn at random (epsilon-greedy exploration),
# false when it is the argmax of q_values.
bool explored
# The exploration rate in force for this decision, 0..1.
float64 epsilon
