"""The MuJoCo physics testbed: the simulated subjects, their walker, sensing and metabolics."""
