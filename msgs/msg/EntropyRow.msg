# Entropy of the box's rotation for one team size; one row of an
# EntropyReport. All entropies are in bits (base-2 logarithm).

# Number of agents in the team.
uint32 team_size
# Total entropy of the team's rotation distribution, bits.
float64 total_entropy_bits
# Effective entropy (the part of the total that counts under the report's
# threshold_deg), computed exactly, bits.
float64 effective_entropy_bits
# The same effective entropy estimated by Monte Carlo sampling, bits.
float64 monte_carlo_effective_entropy_bits
# Standard error of the Monte Carlo estimate, bits.
float64 monte_carlo_standard_error_bits
