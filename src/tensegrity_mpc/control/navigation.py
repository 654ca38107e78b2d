"""Where the navigation controllers used to live; kept so that existing imports work.

The controllers now have a module each: ``control.settings`` (``MPPISettings``),
``control.base``, ``control.cost`` (``NavigationCost``), ``control.mppi_controller``
(``MPPIController``), ``control.hybrid`` (Algorithm 1), ``control.recovery``
(``StallRecovery``). Pairing a controller with the GNN or with MuJoCo happens in
``tensegrity_mpc.experiments.controllers``.
"""

from tensegrity_mpc.control.base import MPPI_MODES
from tensegrity_mpc.control.base import BaseController as Controller
from tensegrity_mpc.control.cost import BLOCKED_OFFSET, BLOCKED_SLOPE, BOUNDS_COST, NavigationCost
from tensegrity_mpc.control.hybrid import HybridController, turn_choice
from tensegrity_mpc.control.mppi_controller import MPPIController
from tensegrity_mpc.control.recovery import StallRecovery
from tensegrity_mpc.control.settings import MPPISettings, whole_knots
from tensegrity_mpc.interfaces import Decision, ObservationHistory

__all__ = [
    "BLOCKED_OFFSET",
    "BLOCKED_SLOPE",
    "BOUNDS_COST",
    "MPPI_MODES",
    "Controller",
    "Decision",
    "HybridController",
    "MPPIController",
    "MPPISettings",
    "NavigationCost",
    "ObservationHistory",
    "StallRecovery",
    "turn_choice",
    "whole_knots",
]
