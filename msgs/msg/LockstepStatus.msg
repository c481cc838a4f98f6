# box_world's lockstep health, published on /box_world/diagnostics after
# every step in which an agent was absent or a choice was rejected (and at
# the end of every episode), so a missing or misbehaving agent is visible
# while the team runs. The totals count since box_world started.

# Episode and step the report was made at (the step just completed).
uint32 episode
uint32 step
# Number of agents in the team.
uint32 team_size
# Agents whose choice for this step did not arrive before the timeout; they
# counted as not pushing.
uint32[] absent_agents
# Steps completed, and agent-steps counted absent, in total.
uint64 steps_total
uint64 absent_total
# Choices dropped, in total, by why: for an earlier step or episode (late),
# for a later one (future), a second choice from an agent for the same step
# (duplicate), a region outside 1..6, an agent id outside the team.
uint64 late_choices
uint64 future_choices
uint64 duplicate_choices
uint64 invalid_region_choices
uint64 unknown_agent_choices
