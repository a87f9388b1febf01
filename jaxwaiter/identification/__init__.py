"""Dynamic identification: regressor, base parameters, exciting trajectories, least squares,
and a model file of the identified robot (docs/formulation.md, the dynamic model; the paper's eq. 1).

    regressor.py   Theta(q, qd, qdd), tau = Theta p; the standard parameter ordering and names
    base.py        base parameters by pivoted QR: rank, the map K (p_b = K p), names
    excitation.py  rest-to-rest Fourier trajectories minimising cond(W_b) within the limits
    estimate.py    weighted least squares, standard deviations, filtered derivatives
    modelfile.py   a physically consistent standard parameter set; MJCF writer; reload check
    data.py        the CSV format (read / write)
    simulate.py    synthetic data of a perturbed robot
    workflow.py    the ``jaxwaiter identify`` pipeline
"""

from .base import BaseParameters, base_parameters
from .estimate import Identification, filtered_derivatives, identify
from .excitation import FourierTrajectory, optimise_excitation
from .modelfile import consistent_parameters, robot_to_mjcf, write_mjcf
from .regressor import (
    parameter_names,
    regressor,
    stacked_regressor,
    standard_parameters,
)

__all__ = [
    "BaseParameters",
    "FourierTrajectory",
    "Identification",
    "base_parameters",
    "consistent_parameters",
    "filtered_derivatives",
    "identify",
    "optimise_excitation",
    "parameter_names",
    "regressor",
    "robot_to_mjcf",
    "stacked_regressor",
    "standard_parameters",
    "write_mjcf",
]
