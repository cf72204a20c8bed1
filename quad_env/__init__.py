"""QuadFIBS: the paper's quadrotor plant, IBS controller, scenarios and Gymnasium envs.

Importing the package registers ``QuadFIBS-v0`` (single env and native vector env).
"""

from gymnasium.envs.registration import register, registry

from quad_env.ibs import PAPER_GAINS, IBSGains
from quad_env.params import DEFAULT_PARAMS, DESIGN_PARAMS, PlantModel, QuadParams
from quad_env.reward import RewardConfig
from quad_env.scenarios import SCENARIOS, Scenario, get_scenario
from quad_env.simulator import ClosedLoop, Rates
from quad_env.task import TrackingTask

ENV_ID = "QuadFIBS-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="quad_env.env:QuadFIBSEnv",
        vector_entry_point="quad_env.vector_env:QuadFIBSVectorEnv",
    )

__all__ = [
    "DEFAULT_PARAMS",
    "DESIGN_PARAMS",
    "ENV_ID",
    "PAPER_GAINS",
    "SCENARIOS",
    "ClosedLoop",
    "IBSGains",
    "PlantModel",
    "QuadParams",
    "Rates",
    "RewardConfig",
    "Scenario",
    "TrackingTask",
    "get_scenario",
]
