"""Breath generation: when breaths end and what the mask measures (for simulated backends).

A simulated backend knows the noise-free metabolic cost; this module turns it into what a
metabolic cart reports breath by breath: irregular breath intervals around a mean rate, eq. 1
dynamics with the subject's tau (`bilo.sensor`), and additive measurement noise whose SD is set
by the signal-to-noise ratio. For robustness studies the noise can be heavy-tailed, carry
occasional outlier breaths, and breaths can go missing (the cart reports nothing; the next
reported breath's interval spans the gap).

SNR convention: SNR = (gross metabolic power of unpowered walking) / (noise SD). Breath-by-breath
noise is roughly independent of the metabolic rate (physiology.md), so one SD per subject. The
SNR of about 4 is a person's figure; a simulated body whose gross cost is not a person's gets
the noise a person's cart reading would carry (`PERSON_UNPOWERED_NET_W_PER_KG`), not a noise
that grows with its own cost.
"""

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from bilo.backend import Breath
from bilo.errors import ConfigError
from bilo.sensor import step
from bilo.validation import check_range, split_known

NOISE_KINDS = ("gaussian", "student-t")
#: A person's net metabolic power walking in the seed's device worn unpowered (W/kg): the seed's
#: landscapes fall 0.80 W/kg from their highest cost, 19.6% of it (Table II), so about 4.1; with
#: a standing cost of about 1.4, a gross cost of about 5.5 W/kg and at SNR 4 a noise SD of about
#: 1.4 W/kg (the analytic backend's subjects alike).
PERSON_UNPOWERED_NET_W_PER_KG = 0.80 / 0.196
#: The fields of `BreathSettings` a user may set as backend options (`--backend-opt`). Tau
#: belongs to the subject; `noise_sd` replaces the SD the subject's SNR gives (`subject_breathing`).
OPTIONS = (
    "noise_sd",
    "noise",
    "noise_df",
    "outlier_rate",
    "outlier_sd_factor",
    "missing_rate",
    "interval_cv",
)


@dataclass(frozen=True)
class BreathSettings:
    """How one simulated subject breathes and how the cart measures it.

    Attributes:
        tau_s: the metabolic time constant (s).
        noise_sd: the SD of the additive measurement noise (W/kg).
        rate_per_min: mean breathing rate while walking (seed: about 19 per minute).
        interval_cv: coefficient of variation of the breath intervals (breath-to-breath
            irregularity; an assumption, about 0.25 for walking adults).
        min_interval_s: shortest breath (s).
        noise: ``"gaussian"`` (default) or ``"student-t"`` (heavy tails, same SD).
        noise_df: degrees of freedom of the Student-t noise (> 2, so that the SD exists).
        outlier_rate: fraction of breaths with an extra error (a cough, a swallowed breath).
        outlier_sd_factor: that extra error's SD as a multiple of `noise_sd`.
        missing_rate: fraction of breaths the cart never reports.
    """

    tau_s: float
    noise_sd: float
    rate_per_min: float = 19.0
    interval_cv: float = 0.25
    min_interval_s: float = 1.0
    noise: str = "gaussian"
    noise_df: float = 3.0
    outlier_rate: float = 0.0
    outlier_sd_factor: float = 5.0
    missing_rate: float = 0.0

    def __post_init__(self) -> None:
        check_range("rate_per_min", self.rate_per_min, 4, 60)
        check_range("interval_cv", self.interval_cv, 0, 1)
        check_range("min_interval_s", self.min_interval_s, 0.2, 60.0 / self.rate_per_min)
        check_range("tau_s", self.tau_s, 10, 600)
        check_range("noise_sd", self.noise_sd, 0, None)
        if self.noise not in NOISE_KINDS:
            raise ConfigError(f"noise must be one of {NOISE_KINDS} (got {self.noise!r})")
        check_range("noise_df", self.noise_df, 2, 1000, low_open=True)
        check_range("outlier_rate", self.outlier_rate, 0, 0.5)
        check_range("outlier_sd_factor", self.outlier_sd_factor, 0, 100)
        check_range("missing_rate", self.missing_rate, 0, 0.5)

    @property
    def mean_interval_s(self) -> float:
        return 60.0 / self.rate_per_min


class BreathSensor:
    """The state of one subject's metabolic measurement: time, the eq. 1 state, and the noise.

    Call `next_interval` to learn when the next breath ends, advance the world that long, then
    `measure` with the cost averaged over that interval. Random draws that an option does not
    need are not made, so the default Gaussian stream is the same whatever options exist.
    """

    def __init__(self, settings: BreathSettings, rng: np.random.Generator, y0: float) -> None:
        self.settings = settings
        self._rng = rng
        self.y = float(y0)
        self.t_s = 0.0

    def next_interval(self) -> float:
        """Draw the length of the next breath (gamma-distributed, floored at the minimum)."""
        s = self.settings
        if s.interval_cv == 0:
            return s.mean_interval_s
        shape = 1.0 / s.interval_cv**2
        h = float(self._rng.gamma(shape, s.mean_interval_s / shape))
        return max(h, s.min_interval_s)

    def measure(self, h_s: float, x_mean: float) -> float | None:
        """End a breath of length `h_s` with mean cost `x_mean`.

        Returns the noisy measurement, or None if the cart misses this breath.
        """
        s = self.settings
        self.y = step(self.y, x_mean, h_s, s.tau_s)
        self.t_s += h_s
        if s.missing_rate and self._rng.random() < s.missing_rate:
            return None
        if s.noise == "gaussian":
            error = float(self._rng.normal(0.0, s.noise_sd))
        else:
            # A Student-t variable has variance df / (df - 2); scale it to the same SD.
            scale = s.noise_sd * np.sqrt((s.noise_df - 2.0) / s.noise_df)
            error = float(self._rng.standard_t(s.noise_df)) * scale
        if s.outlier_rate and self._rng.random() < s.outlier_rate:
            error += float(self._rng.normal(0.0, s.outlier_sd_factor * s.noise_sd))
        return self.y + error

    def breathe(self, advance: Callable[[float], tuple[float, float]]) -> Breath:
        """The next breath the cart reports, the world moved on by `advance`.

        `advance(h)` moves the world on by about `h` seconds and returns the time it really
        moved (a physics world moves in whole control ticks) and the mean gross cost (W/kg)
        over it. A missed breath's time is added to the next reported breath's interval, as a
        cart's timestamps would show.
        """
        h_total = 0.0
        while True:
            h, x_mean = advance(self.next_interval())
            h_total += h
            y = self.measure(h, x_mean)
            if y is not None:
                return Breath(t_s=self.t_s, h_s=h_total, y=y)


def subject_breathing(tau_s: float, noise_sd: float, options: Mapping[str, Any]) -> BreathSettings:
    """A simulated subject's breath model: its tau and the noise SD its SNR gives, with the
    user's `OPTIONS` on top.

    An option `noise_sd` (W/kg) replaces the subject's own: a cart noisier or quieter than the
    SNR convention makes it.
    """
    return BreathSettings(tau_s=tau_s, **{"noise_sd": noise_sd, **options})


def split_options(
    options: Mapping[str, Any], own: tuple[str, ...], backend: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """A backend's options split into (breath model fields, the backend's own options).

    Raises `ConfigError` naming any option that is neither.
    """
    return split_known(options, OPTIONS, own, f"{backend} option")
