# One agent's choice of where to push the box in one step, published by each
# agent on /team/push_choice in reply to a BoxState.

# Regions of the box's perimeter an agent can push at; 1-based, as in the
# paper (Ji & Jin 2024). Any other value is invalid.
uint8 REGION_1=1
uint8 REGION_2=2
uint8 REGION_3=3
uint8 REGION_4=4
uint8 REGION_5=5
uint8 REGION_6=6

# The agent that made the choice (its id within the team).
uint32 agent_id
# Episode and step of the BoxState this choice answers.
uint32 episode
uint32 step
# The region pushed at, one of REGION_1..REGION_6.
uint8 region
