"""The `sim` backend: the MuJoCo walker in the loop, measured breath by breath.

Each breath, the physics walks on for the breath's length (drawn by the breath sensor of
`bilo.breath`, in whole control ticks) and the metabolic model's energy over it, divided by its
length, is the breath's true mean cost; eq. 1 dynamics with the subject's tau and the noise at
the subject's SNR make the measurement. Every setting the optimizer asks for (the onset, and the
actuation end where it is a parameter) goes to the device's controller, which each leg takes at
its next heel strike (`sim.controller.PhaseThresholdController.schedule`): a change between
breaths never cuts a stance's actuation short or starts it part-way. (Applied at once instead,
a jump from 0.13 to 0.58 at one moment of the stride felled subject 1 on its SSCM day of seed 1,
2.6 s later; the abrupt switches are `experiments/switch_robustness/`'s batteries.)
Standing is the metabolic model's standing cost with the physics at rest; walking (unpowered or
powered) goes on without a break from one walking condition to the next, as on a treadmill. When
the subject starts walking, the walker first walks `PREROLL_S` unassisted and unmeasured (the
treadmill's start-up: the simulated person's start from a standing pose at full speed is not a
person's, and the device's controller needs five strides for its phase estimate), with the
device worn unpowered, as its landscape was measured. The device is the one its landscape was
measured with (`sim.landscape.LandscapeConfig.exo`).

The subject's ground truth (true optimum, reduction possible, the noise SD's reference cost) is
its measured landscape (`sim.landscape`), shipped or cached: over the onset, or over the onset
and the end (the two-parameter `sim.landscape.Surface`).

The backend option ``person`` picks who walks (`sim.walker.WalkerConfig.person`): ``tracking``
(the default) or ``reflex``, the muscle-and-reflex person whose response to the device emerges
from its physics; each person has its own landscapes, measured with the device fitted to its
gait. The option ``belt_gain`` makes the tracking person keep its place on the treadmill's belt
(`sim.walker.WalkerConfig.belt_gain`; default 0, its own pace, which moves with the onset by
2-6%), and ``slack_dorsiflexion_deg`` fits the device's strap to be slack only up to that ankle
angle at OFF pressure (`sim.walker.WalkerConfig.fitted_exo`; default the person's fit, 25
degrees for the tracking person), and ``motor_noise`` adds torque fluctuations to the tracking
person's joints (`sim.walker.WalkerConfig.motor_noise`; default 0): their landscapes are then
computed on first use and cached, and the same person in the same device walks in the loop, its
fluctuations drawn from the session's seed (its landscape's walks all draw one set). The
`surrogate` backend takes the same options.
"""

import logging
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from bilo.backend import (
    Backend,
    BackendRequest,
    Breath,
    GroundTruth,
    Mode,
    Setting,
    SubjectInfo,
)
from bilo.breath import (
    PERSON_UNPOWERED_NET_W_PER_KG,
    BreathSensor,
    BreathSettings,
    split_options,
    subject_breathing,
)
from bilo.errors import ConfigError, RunError
from bilo.parameters import check_setting, require_parameters
from sim import landscape
from sim.landscape import Landscape, LandscapeConfig
from sim.provenance import default_cache_dir
from sim.recording import WalkRecorder
from sim.subjects import Subject
from sim.subjects import subject as draw_subject
from sim.walk import walk_until
from sim.walker import Walker

LOG = logging.getLogger(__name__)
PREROLL_S = 20.0
# The options of the sim and surrogate backends beside the breath model's (`walks_of`).
OWN_OPTIONS = ("person", "belt_gain", "slack_dorsiflexion_deg", "motor_noise")
TICKS_PER_CHUNK = 250


class SimBackend(Backend):
    """One simulated subject walking with the device; see the module docstring.

    `walks` says who walks and with which device, as `terrain` was measured (default: the
    tracking person); `truth` is the ground truth if not `terrain`'s (a surface's).
    """

    def __init__(
        self,
        subject: Subject,
        terrain: Landscape,
        breathing: BreathSettings,
        rng: np.random.Generator,
        walks: LandscapeConfig | None = None,
        truth: GroundTruth | None = None,
        noise_seed: int = 0,
    ) -> None:
        walks = walks or LandscapeConfig()
        self._person = subject
        self._config = replace(walks.walker_config, noise_seed=noise_seed)
        self._exo = walks.exo
        self._truth = truth or terrain.truth()
        self._info = SubjectInfo(subject.number, subject.body.mass_kg, subject.tau_s, self._truth)
        self._breathing = breathing
        self._rng = rng
        self._sensor: BreathSensor | None = None
        self._walker: Walker | None = None
        self._p: tuple[float, ...] | None = None
        self._recorder: WalkRecorder | None = None

    @property
    def subject(self) -> SubjectInfo:
        return self._info

    @property
    def walker(self) -> Walker | None:
        """The walker while the subject walks; None while it stands."""
        return self._walker

    def set_mode(self, mode: Mode, setting: Setting | None = None) -> Setting | None:
        p = None if setting is None else self._values(setting)
        if mode is Mode.POWERED and p is None:
            raise ConfigError(
                f"a powered condition needs a setting of {list(self._truth.parameters)}"
            )
        if self._sensor is None:
            self._sensor = BreathSensor(self._breathing, self._rng, y0=self._truth.gross(mode, p))
        if mode is Mode.STANDING:
            self._walker = None
            self._p = None
            return None
        walker = self._walking()
        if mode is Mode.UNPOWERED:
            walker.set_device("unpowered")
            self._p = None
            return None
        assert p is not None
        self._power(walker, p)
        return setting

    def apply(self, setting: Setting) -> Setting:
        p = self._values(setting)
        if self._sensor is None:
            return self.set_mode(Mode.POWERED, setting) or setting
        self._power(self._walking(), p)
        return setting

    def next_breath(self) -> Breath:
        if self._sensor is None:
            raise ConfigError("set a mode before asking for breaths")
        return self._sensor.breathe(self._advance)

    def record(self, stream: Any, rates: Mapping[str, float] | None = None) -> WalkRecorder:
        """Record the walker (bodies, forces, device, metabolics) to the run's stream, at the
        `WalkRecorder`'s rates ``body_hz`` and ``scalar_hz`` unless `rates` gives them."""
        given = dict(rates or {})
        unknown = sorted(set(given) - {"body_hz", "scalar_hz"})
        if unknown:
            raise ConfigError(f"unknown rerun rate(s) {unknown} (known: body_hz, scalar_hz)")
        model = Walker(self._person, self._config, exo=self._exo).model
        self._recorder = WalkRecorder(stream, model, **given)
        return self._recorder

    def close(self) -> None:
        self._walker = None

    def _walking(self) -> Walker:
        if self._walker is None:
            walker = Walker(self._person, self._config, exo=self._exo)
            walk_until(walker, PREROLL_S, TICKS_PER_CHUNK)
            if walker.fell:
                raise RunError(f"subject {self._person.number} fell while starting to walk")
            self._walker = walker
        return self._walker

    def _values(self, setting: Setting) -> tuple[float, ...]:
        return check_setting(setting, self._truth.parameters, "the sim backend")

    def _power(self, walker: Walker, p: tuple[float, ...]) -> None:
        self._p = p
        walker.set_device("powered", *p, at_heel_strike=True)

    def _advance(self, h: float) -> tuple[float, float]:
        """Walk (or stand) about `h` seconds: (seconds elapsed, mean gross cost W/kg)."""
        walker = self._walker
        if walker is None:
            return h, self._truth.standing_w_per_kg
        dt = walker.tick_s
        ticks = max(1, round(h / dt))
        energy = walker.metabolics.energy_j
        start = walker.time
        recorder = self._recorder
        if recorder is None:
            walker.step(ticks)
        else:
            assert self._sensor is not None
            recorder.follow(walker, self._sensor.t_s - start)
            recorder.walk(ticks)
        if walker.fell:
            setting = "unpowered" if self._p is None else self._label(self._p)
            raise RunError(
                f"subject {self._person.number} fell after {walker.time:.1f} s of walking "
                f"({setting})"
            )
        elapsed = walker.time - start
        return elapsed, (walker.metabolics.energy_j - energy) / elapsed / self._info.mass_kg

    def _label(self, p: tuple[float, ...]) -> str:
        return ", ".join(
            f"{name} = {v:.3f}" for name, v in zip(self._truth.parameters, p, strict=True)
        )


def breathing_of(subject: Subject, terrain: Landscape, options: dict[str, Any]) -> BreathSettings:
    """The subject's breath model: its tau, noise SD from its SNR, plus the user's options.

    The SNR is applied to a person's gross cost (standing plus
    `bilo.breath.PERSON_UNPOWERED_NET_W_PER_KG`), not to the walker's: the walker's net cost in
    the unpowered device is not a person's (5.27-5.63 W/kg for subjects 0-7 against the seed's
    4.1), and a cart's breath-to-breath noise does not grow with the metabolic rate
    (physiology.md).
    """
    gross = terrain.standing_w_per_kg + PERSON_UNPOWERED_NET_W_PER_KG
    return subject_breathing(subject.tau_s, gross / subject.snr, options)


def walks_of(options: Mapping[str, Any]) -> LandscapeConfig:
    """How the subject's landscape is walked and who walks in the loop: the `OWN_OPTIONS` given,
    as `LandscapeConfig`'s fields (which checks them): the person the option ``person`` names
    (default tracking), keeping its place on the belt as hard as ``belt_gain`` says (default 0:
    its own pace; `WalkerConfig.belt_gain`), the device's strap slack up to
    ``slack_dorsiflexion_deg`` (default: the person's fit; `WalkerConfig.fitted_exo`), with
    ``motor_noise`` (default 0; `WalkerConfig.motor_noise`)."""
    return LandscapeConfig(**{name: options[name] for name in OWN_OPTIONS if name in options})


def who_walks(walks: LandscapeConfig) -> str:
    """Who walks the landscape, in words: ``tracking person`` or, keeping its place on the
    belt in a device whose strap is slack up to 15 degrees, ``tracking person, belt gain 1,
    strap slack to 15 deg``."""
    belt = f", belt gain {walks.belt_gain:g}" if walks.belt_gain else ""
    slack = walks.slack_dorsiflexion_deg
    strap = "" if slack is None else f", strap slack to {slack:g} deg"
    noise = f", motor noise {walks.motor_noise:g}" if walks.motor_noise else ""
    return f"{walks.person} person{belt}{strap}{noise}"


def landscape_of(subject: Subject, walks: LandscapeConfig) -> Landscape:
    """The subject's landscape, saying so on stderr when it must be computed first."""
    if landscape.find(subject.number, walks) is None:
        LOG.warning(
            "subject %d: computing its landscape (%s) once (about a minute), cached under %s",
            subject.number,
            who_walks(walks),
            default_cache_dir(),
        )
    return landscape.load(subject, walks)


def truth_of(
    subject: Subject, terrain: Landscape, parameters: tuple[str, ...], walks: LandscapeConfig
) -> GroundTruth:
    """The subject's ground truth over `parameters`: its landscape, or its surface."""
    require_parameters(parameters, (("onset",), ("onset", "end")), "the simulated subject")
    if parameters == ("onset",):
        return terrain.truth()
    config = landscape.SurfaceConfig(walks=walks)
    if landscape.find(subject.number, config) is None:
        LOG.warning(
            "subject %d: computing its onset-by-end surface (%s) once (a few minutes), "
            "cached under %s",
            subject.number,
            who_walks(walks),
            default_cache_dir(),
        )
    return landscape.load_surface(subject, config).truth()


def create(request: BackendRequest) -> SimBackend:
    """Entry point of group ``bilo.backends``; options are `OWN_OPTIONS` (`walks_of`) and the
    fields of `BreathSettings`."""
    options, own = split_options(request.options, OWN_OPTIONS, "sim")
    walks = walks_of(own)
    subject = draw_subject(request.subject)
    terrain = landscape_of(subject, walks)
    truth = truth_of(subject, terrain, request.parameters, walks)
    entropy = np.random.SeedSequence(request.seed)
    rng = np.random.default_rng(entropy)
    breathing = breathing_of(subject, terrain, options)
    # The session's own motor noise, from its seed without drawing on the breaths' stream (a
    # SeedSequence's state is a pure function of its entropy).
    noise_seed = int(entropy.generate_state(1, np.uint64)[0] >> 1)
    return SimBackend(subject, terrain, breathing, rng, walks, truth=truth, noise_seed=noise_seed)
