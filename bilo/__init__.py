"""bilo: body-in-the-loop optimization of assistive devices, simulated and on the rig.

This package is what runs on the rig PC: the breath sensor model, the fits, the optimizers, SSCM
analysis, the backend interface and the loop, run records and the command line. It is pure
numpy/scipy; the MuJoCo world lives in the separate `sim` package, reached through entry points.
"""

__version__ = "0.1.0"
