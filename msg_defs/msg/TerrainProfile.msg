# A terrain profile along the robot's x axis: the ground height and the Coulomb
# friction coefficient, each with a mean and a standard deviation per sample
# (what an elevation-mapping pipeline estimates). Values between samples are
# interpolated, beyond the ends held constant. The contacts see the local surface:
# phi is the distance to it, the contact normal and tangent follow its slope, and
# the ERM uses sigma_phi and sigma_mu at the contact's x.
# An empty x means "no profile": flat terrain as TerrainUncertainty describes it.

# Sample positions along x, in metres (m), strictly increasing.
float64[] x

# Mean ground height at each sample, in metres (m), world frame (same length as x).
float64[] height_mean

# Standard deviation of the ground height at each sample, in metres (m), >= 0.
float64[] height_sigma

# Mean Coulomb friction coefficient at each sample (dimensionless, > 0).
float64[] friction_mean

# Standard deviation of the friction coefficient at each sample (>= 0).
float64[] friction_sigma

# "smooth" (default when empty: C-infinity, the piecewise-linear profile
# convolved with a logistic kernel of width `smoothing`) or "linear".
string interpolation

# Width of the smooth interpolation, in metres (m). 0 = a tenth of the smallest
# sample spacing, at most 0.05 m.
float64 smoothing

# Correlation length along x of sampled terrains, in metres (m): squared-
# exponential covariance exp(-(x_i - x_j)^2 / (2 l^2)). 0 = samples independent.
float64 correlation_length
