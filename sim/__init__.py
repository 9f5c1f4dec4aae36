"""The MuJoCo physics testbed: the simulated subjects, their walker, sensing and metabolics.

Importing `sim` registers the Gymnasium environment ``bilo/ExoWalk-v0`` (`sim.gym_env`).
"""

from sim import gym_env

gym_env.register()
