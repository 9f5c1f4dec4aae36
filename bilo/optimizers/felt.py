r"""Felt et al.'s gradient search on instantaneous cost (Felt, Selinger, Donelan and Remy 2015,
PLoS One 10:e0135342, "Body-in-the-loop": the seed's predecessor).

The seed's method without its confidence test: the same oscillating exploration about
:math:`p_k` (eq. 2), the same linear model through the sensor dynamics (eqs. 4-8) fitted to a
fixed window of breaths, and a step along its gradient (eqs. 12-13) after *every* window, however
uncertain the gradient. Every window has the first evaluation's length (no growth, eq. 3 with
:math:`\delta = 0`), and breaths are never kept across a step. This is
`bilo.optimizers.koller.KollerOptimizer` with the Akaike test always passed, which is what makes
the two comparable on the same subjects: the difference is the confidence test alone.
"""

from bilo.errors import ConfigError
from bilo.optimizers.base import OptimizerRequest
from bilo.optimizers.koller import KollerOptimizer, settings_for


class FeltOptimizer(KollerOptimizer):
    """Steps after every window; see the module docstring."""

    name = "felt"

    def _confident(self, w1: float) -> bool:
        return True


def create(request: OptimizerRequest) -> FeltOptimizer:
    """Entry point of group ``bilo.optimizers``; options are `KollerSettings` fields."""
    if "delta" in request.options:
        raise ConfigError("felt's windows do not grow: delta is not an option")
    return FeltOptimizer(settings_for(request, delta=0.0), request.start, request.parameters)
