"""Dynamic identification: regressor, base parameters, exciting trajectories, least squares,
and a model file of the identified robot (problem.md section 8, the paper's eq. 1)."""
