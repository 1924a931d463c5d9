"""Physics replay of plans in MuJoCo (``kpamctl simulate``, ``kpamctl eval --physics``).

Needs the ``physics`` extra (``pip install 'kpamctl[physics]'``): importing this package imports
``mujoco`` and raises ``ImportError`` without it. Nothing on the planning path imports it.
See docs/physics.md.
"""

from kpamctl.sim.result import EXECUTION_FAILURE, GRASP_FAILURE, PlaceError, SceneContact, SimulationResult
from kpamctl.sim.simulate import SimOptions, simulate_plan
from kpamctl.sim.true_object import TrueObject, load_true_object

__all__ = [
    "simulate_plan", "SimOptions", "SimulationResult", "SceneContact", "PlaceError",
    "GRASP_FAILURE", "EXECUTION_FAILURE", "TrueObject", "load_true_object",
]
