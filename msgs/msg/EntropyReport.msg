# The analyst's entropy analysis over team sizes, published on
# /analyst/entropy_report; the team size with the best effective entropy is
# the predicted optimal team size.

# Rotation one agent's push gives the box, degrees.
float64 unit_rotation_deg
# Rotation threshold the effective entropy uses, degrees.
float64 threshold_deg
# Team size the analysis predicts as optimal (number of agents).
uint32 optimal_team_size
# Number of episodes whose rotation events went into this report.
uint64 episodes_analysed
# One row per team size analysed, in increasing team_size.
EntropyRow[] rows
