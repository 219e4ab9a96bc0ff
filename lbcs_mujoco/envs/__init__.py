"""Gymnasium environments on lbcs_mujoco's Simulation (the `[gym]` extra: `pip install .[gym]`).

    import gymnasium
    import lbcs_mujoco.envs                   # registers lbcs_mujoco/CarSwarm-v0
    env = gymnasium.make("lbcs_mujoco/CarSwarm-v0", scenario="single_car", backend="ode")
    obs, info = env.reset(seed=0)

`CarSwarmEnv` (car_swarm.py) says what an action, an observation and a reward are. Importing
`lbcs_mujoco` never imports this package, so only its users need gymnasium.
"""

from gymnasium.envs.registration import register

from .car_swarm import CarSwarmEnv

ENV_ID = "lbcs_mujoco/CarSwarm-v0"

register(id=ENV_ID, entry_point="lbcs_mujoco.envs.car_swarm:CarSwarmEnv")

__all__ = ["ENV_ID", "CarSwarmEnv"]
