# Model of the uncertain terrain under the robot's contacts.
# The planner treats the ground height and the Coulomb friction coefficient
# as independent random variables with these means and standard deviations,
# each of the law named below (normal, N(mean, sigma^2), by default).
# A sigma of 0 means "known exactly". All-zero fields in a PlanRequest mean
# "use the scenario default from config/".

# Mean ground height offset, in metres (m), relative to the nominal ground
# plane z = 0 of the model (positive = ground higher).
float64 height_mean

# Standard deviation of the ground height, in metres (m). Must be >= 0.
float64 height_sigma

# Mean Coulomb friction coefficient (dimensionless, >= 0).
float64 friction_mean

# Standard deviation of the friction coefficient (dimensionless, >= 0).
float64 friction_sigma

# The law of each uncertain quantity, by name: "gaussian" (the paper's normal law) or
# "logistic" (the authors' alternative, heavier tails), with the mean and standard
# deviation above. Empty = the scenario's terrain section (default gaussian).
string height_distribution
string friction_distribution
