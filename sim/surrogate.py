"""The `surrogate` backend: a simulated subject's landscape through the same breath sensor.

The same subjects as `sim`, without the physics in the loop: the subject's steady-state costs
are its measured landscape (`sim.landscape`, computed once by the walker and cached), smoothly
interpolated (over the onset, or the onset and the actuation end), and the breaths come from the
same breath model with the same tau, SNR and options as the `sim` backend's (``person`` and
``belt_gain`` among them: whose landscape). What it leaves out is the physics' own
breath-to-breath variability and the transients of the gait's adaptation, so it is the cheap
stand-in for algorithm tuning over thousands of runs, and `sim` is the check.
"""

import numpy as np

from bilo.backend import BackendRequest, SubjectInfo
from bilo.backends.steady import SteadyStateBackend
from bilo.breath import split_options
from sim.backend import OWN_OPTIONS, breathing_of, landscape_of, truth_of, walks_of
from sim.subjects import subject as draw_subject


def create(request: BackendRequest) -> SteadyStateBackend:
    """Entry point of group ``bilo.backends``; options are `sim.backend.OWN_OPTIONS`
    (`sim.backend.walks_of`) and the fields of `BreathSettings`."""
    options, own = split_options(request.options, OWN_OPTIONS, "surrogate")
    walks = walks_of(own)
    subject = draw_subject(request.subject)
    terrain = landscape_of(subject, walks)
    truth = truth_of(subject, terrain, request.parameters, walks)
    info = SubjectInfo(subject.number, subject.body.mass_kg, subject.tau_s, truth)
    rng = np.random.default_rng(np.random.SeedSequence(request.seed))
    return SteadyStateBackend(info, breathing_of(subject, terrain, options), rng, "surrogate")
