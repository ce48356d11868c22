"""warpfilm: bacterial biofilms growing in a hydrogel, on NVIDIA Warp kernels.

Public API: ``Parameters`` (and its sections), ``Box``, ``Model`` (with ``model.gel``, built by
``warpfilm.gel.Gel.build``), ``State``, ``Control``, ``Simulation``, ``build_scene`` (a scene's
model and simulation), ``evaluate`` (per-term energies, forces and moments for given
configurations), ``open_run`` (read a run file), ``units``.
"""
__version__ = "0.1.0"

import warp as _wp

_wp.config.quiet = True
_wp.config.log_level = max(_wp.config.log_level, _wp.LOG_WARNING)  # no per-module load lines

from . import units  # noqa: E402
from .evaluate import evaluate_cell_contact, evaluate_cell_gel, evaluate_substrate  # noqa: E402
from .io import open_run  # noqa: E402
from .model import Box, Control, Model, State, stability_estimate  # noqa: E402
from .params import (  # noqa: E402
    CellParams,
    DynamicsParams,
    GelParams,
    NumericsParams,
    ParameterError,
    Parameters,
    SubstrateParams,
)
from .runner import build_scene  # noqa: E402
from .simulation import Simulation, SimulationError  # noqa: E402

__all__ = [
    "Box", "CellParams", "Control", "DynamicsParams", "GelParams", "Model", "NumericsParams", "ParameterError", "Parameters",
    "Simulation", "SimulationError", "State", "SubstrateParams", "evaluate_cell_contact", "evaluate_cell_gel",
    "build_scene", "evaluate_substrate", "open_run", "stability_estimate", "units",
]
