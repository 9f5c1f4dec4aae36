"""The sim and surrogate backends: physics breath by breath, and the same subject without it."""

import json

import numpy as np
import pytest
from scipy import stats

from bilo.backend import BackendRequest, Mode
from bilo.breath import BreathSettings
from bilo.cli import main
from bilo.errors import ConfigError
from sim import backend as sim_backend
from sim import surrogate
from sim.backend import PREROLL_S, SimBackend, breathing_of
from sim.landscape import LandscapeConfig
from sim.person import TrackingPerson
from sim.reflex import ReflexPerson
from sim.subjects import subject


def _noise_free(terrain, seed=0):
    person = subject(0)
    breathing = BreathSettings(tau_s=person.tau_s, noise_sd=0.0)
    return SimBackend(person, terrain, breathing, np.random.default_rng(seed))


def _recovered_cost(breaths, tau, y0):
    """Invert eq. 1: the mean cost of each breath from consecutive noise-free measurements."""
    y = np.array([y0] + [b.y for b in breaths])
    h = np.array([b.h_s for b in breaths])
    return (y[1:] - (1 - h / tau) * y[:-1]) * tau / h


def test_standing_then_walking_breath_by_breath(terrain):
    backend = _noise_free(terrain)
    tau = backend.subject.tau_s
    backend.set_mode(Mode.STANDING)
    standing = [backend.next_breath() for _ in range(5)]
    assert backend.walker is None
    np.testing.assert_allclose(_recovered_cost(standing, tau, 1.4), 1.4, rtol=1e-9)
    backend.set_mode(Mode.UNPOWERED)
    walking = [backend.next_breath() for _ in range(15)]
    walker = backend.walker
    assert walker is not None and not walker.fell
    # Breaths last whole control ticks, and the physics walked exactly as long as they lasted
    # (after its unmeasured start-up).
    assert sum(b.h_s for b in walking) == pytest.approx(walker.time - PREROLL_S, abs=1e-9)
    assert walking[-1].t_s == pytest.approx(sum(b.h_s for b in standing + walking))
    x = _recovered_cost(walking, tau, standing[-1].y)
    # Gross cost of walking: standing plus several W/kg of the walker's own joint work.
    assert np.all((x > 1.4 + 2.0) & (x < 25.0))


def test_the_device_follows_every_setting(terrain):
    backend = _noise_free(terrain)
    backend.set_mode(Mode.POWERED, {"onset": 0.3})
    walker = backend.walker
    assert walker is not None and walker.device is not None
    device = walker.device
    assert device.mode == "powered" and device.controller.p == 0.3
    backend.next_breath()
    assert max(device.tension()) >= 0.0
    backend.apply({"onset": 0.45})
    backend.next_breath()
    assert device.controller.p == 0.45
    backend.set_mode(Mode.UNPOWERED)
    assert device.mode == "unpowered"
    backend.next_breath()
    assert device.valves_on == (False, False)


def test_same_seed_same_breaths(terrain):
    def breaths(seed):
        person = subject(0)
        backend = SimBackend(
            person, terrain, breathing_of(person, terrain, {}), np.random.default_rng(seed)
        )
        backend.set_mode(Mode.POWERED, {"onset": 0.25})
        return [backend.next_breath() for _ in range(8)]

    assert breaths(3) == breaths(3)
    assert breaths(3) != breaths(4)


def test_noise_follows_the_subjects_snr_on_a_persons_cost(terrain):
    person = subject(0)
    breathing = breathing_of(person, terrain, {"noise": "student-t"})
    # A person's gross cost in the unpowered device, 1.4 + 4.08 W/kg, not the walker's 6.8.
    person_gross = 1.4 + 0.80 / 0.196
    assert terrain.standing_w_per_kg == 1.4
    assert breathing.noise_sd * person.snr == pytest.approx(person_gross)
    assert terrain.standing_w_per_kg + terrain.unpowered_net_w_per_kg > person_gross + 1.0
    assert breathing.tau_s == person.tau_s and breathing.noise == "student-t"
    # A cart of a given noise in W/kg overrides the SNR's.
    assert breathing_of(person, terrain, {"noise_sd": 1.35}).noise_sd == 1.35


def test_a_carts_failures_reach_a_surrogate_run_from_the_command_line(tmp_path):
    def breaths(name, *options):
        out = tmp_path / name
        argv = ["run", "--backend", "surrogate", "--minutes", "10", "--quiet", "--out", str(out)]
        for option in options:
            argv += ["--backend-opt", option]
        assert main(argv) == 0
        return [json.loads(line) for line in (out / "breaths.jsonl").read_text().splitlines()]

    plain = breaths("plain")
    # 10 minutes at about 19 breaths a minute: about 190 breaths, of which 30% are missed
    # (binomial SD about 6 breaths, 0.03 of the ratio).
    missed = breaths("missed", "missing_rate=0.3")
    assert 0.6 < len(missed) / len(plain) < 0.8
    # A missed breath's time goes into the next one reported: the session still lasts 10 minutes,
    # and some reported breaths span two or more of the plain run's intervals.
    assert missed[-1]["t_s"] == pytest.approx(plain[-1]["t_s"], abs=15.0)
    assert max(b["h_s"] for b in missed) > 1.8 * np.median([b["h_s"] for b in plain])
    # Outliers in 1 of 10 breaths at 8 times the noise's SD: the variance of breath-to-breath
    # changes grows 1 + 0.1 * 64 times, their SD about 2.7-fold (some 19 outliers in 190
    # breaths: this seed's 2.0-fold).
    wild = breaths("wild", "outlier_rate=0.1", "outlier_sd_factor=8")
    spread = [np.std(np.diff([b["y"] for b in run])) for run in (plain, wild)]
    assert spread[1] > 1.5 * spread[0]
    # Heavy tails (Student-t, 3 degrees of freedom) of the same SD: the changes' excess kurtosis,
    # about 0 for Gaussian noise (SE about 0.35 on some 185 breaths), is large.
    heavy = breaths("heavy", "noise=student-t", "noise_df=3")
    kurtosis = [stats.kurtosis(np.diff([b["y"] for b in run])) for run in (plain, heavy)]
    assert abs(kurtosis[0]) < 1.0 < kurtosis[1]


def test_bad_settings_and_options_are_config_errors(terrain):
    backend = _noise_free(terrain)
    with pytest.raises(ConfigError, match="onset"):
        backend.set_mode(Mode.POWERED, {"onset": 0.7})
    with pytest.raises(ConfigError, match="onset"):
        backend.set_mode(Mode.POWERED, {"end": 0.3})
    with pytest.raises(ConfigError, match="set a mode"):
        backend.next_breath()
    with pytest.raises(ConfigError, match="unknown surrogate option"):
        surrogate.create(BackendRequest(subject=0, options={"speed": 2}))


def test_surrogate_is_the_same_subject_without_physics(terrain, monkeypatch):
    monkeypatch.setattr(surrogate, "landscape_of", lambda person, walks: terrain)
    backend = surrogate.create(BackendRequest(subject=0, seed=1))
    truth = backend.subject.truth
    assert truth is not None and truth.p_optimum == terrain.truth().p_optimum
    assert backend.subject.tau_s == subject(0).tau_s
    backend.set_mode(Mode.POWERED, {"onset": 0.3})
    y = np.array([backend.next_breath().y for _ in range(3000)])
    expected = truth.gross(Mode.POWERED, 0.3)
    # The subject's SNR on a person's gross cost (standing 1.4 + 4.08 W/kg), as the sim backend's.
    noise_sd = (1.4 + 0.80 / 0.196) / subject(0).snr
    assert y[200:].mean() == pytest.approx(expected, abs=4 * noise_sd / np.sqrt(y.size - 200))
    assert y.std() == pytest.approx(noise_sd, rel=0.05)


def test_two_parameters_reach_the_device_and_the_surrogate_uses_the_surface(
    terrain, surface, monkeypatch
):
    person = subject(0)
    breathing = BreathSettings(tau_s=person.tau_s, noise_sd=0.0)
    backend = SimBackend(
        person, terrain, breathing, np.random.default_rng(0), truth=surface.truth()
    )
    backend.set_mode(Mode.POWERED, {"onset": 0.2, "end": 0.45})
    controller = backend.walker.device.controller
    assert (controller.p, controller.end) == (0.2, 0.45)
    backend.next_breath()
    backend.apply({"onset": 0.25, "end": 0.5})
    assert (controller.p, controller.end) == (0.25, 0.5)
    with pytest.raises(ConfigError, match=r"takes the parameters \['onset', 'end'\]"):
        backend.apply({"onset": 0.25})
    monkeypatch.setattr(surrogate, "landscape_of", lambda person, walks: terrain)
    monkeypatch.setattr(surrogate, "truth_of", lambda *_: surface.truth())
    cheap = surrogate.create(BackendRequest(subject=0, seed=1, parameters=("onset", "end")))
    cheap.set_mode(Mode.POWERED, {"onset": 0.2, "end": 0.5})
    y = np.array([cheap.next_breath().y for _ in range(2000)])
    expected = surface.truth().gross(Mode.POWERED, (0.2, 0.5))
    noise_sd = (terrain.standing_w_per_kg + terrain.unpowered_net_w_per_kg) / person.snr
    assert y[200:].mean() == pytest.approx(expected, abs=4 * noise_sd / np.sqrt(y.size - 200))


def test_the_person_option_picks_who_walks_and_whose_landscape(reflex_terrain, monkeypatch):
    asked = []

    def reflex_landscape(person, walks):
        asked.append(walks.person)
        return reflex_terrain

    monkeypatch.setattr(sim_backend, "landscape_of", reflex_landscape)
    backend = sim_backend.create(BackendRequest(subject=0, options={"person": "reflex"}))
    assert asked == ["reflex"]
    assert backend.subject.truth.p_optimum == reflex_terrain.truth().p_optimum
    backend.set_mode(Mode.POWERED, {"onset": 0.13})
    breaths = [backend.next_breath() for _ in range(3)]
    walker = backend.walker
    assert walker is not None and isinstance(walker.person, ReflexPerson)
    assert walker.device is not None and walker.device.config.sizing_dorsiflexion_deg == 2.0
    assert all(b.h_s > 0 for b in breaths)
    with pytest.raises(ConfigError, match="person must be tracking or reflex"):
        sim_backend.create(BackendRequest(subject=0, options={"person": "robot"}))
    monkeypatch.setattr(surrogate, "landscape_of", reflex_landscape)
    cheap = surrogate.create(BackendRequest(subject=0, options={"person": "reflex"}))
    assert asked[-1] == "reflex"
    assert cheap.subject.truth.p_optimum == reflex_terrain.truth().p_optimum


@pytest.fixture
def asked(terrain, monkeypatch):
    """The landscape configs the sim and surrogate backends ask for, each given `terrain`."""
    configs = []

    def landscape(person, walks):
        configs.append(walks)
        return terrain

    monkeypatch.setattr(sim_backend, "landscape_of", landscape)
    monkeypatch.setattr(surrogate, "landscape_of", landscape)
    return configs


def test_the_belt_gain_option_puts_a_place_keeping_person_in_the_loop(asked):
    backend = sim_backend.create(BackendRequest(subject=0, options={"belt_gain": 1}))
    # One landscape for 1 and 1.0: the gain is a float in its key.
    assert asked[0] == LandscapeConfig(belt_gain=1.0) and type(asked[0].belt_gain) is float
    backend.set_mode(Mode.UNPOWERED)
    backend.next_breath()
    walker = backend.walker
    assert walker is not None and isinstance(walker.person, TrackingPerson)
    assert walker.person.belt_gain == 1.0
    assert sim_backend.walks_of({}).belt_gain == 0.0
    # The note that a landscape is being computed says whose.
    assert sim_backend.who_walks(asked[0]) == "tracking person, belt gain 1"
    assert sim_backend.who_walks(LandscapeConfig()) == "tracking person"
    for bad in (-1.0, 6, "hard"):
        with pytest.raises(ConfigError, match="belt_gain must be"):
            sim_backend.create(BackendRequest(subject=0, options={"belt_gain": bad}))
    with pytest.raises(ConfigError, match="belt_gain is the tracking person's"):
        sim_backend.create(BackendRequest(subject=0, options={"person": "reflex", "belt_gain": 1}))
    surrogate.create(BackendRequest(subject=0, options={"belt_gain": 0.5}))
    assert asked[-1].belt_gain == 0.5


def test_the_strap_option_fits_the_device_in_the_loop_and_its_landscape(asked):
    options = {"belt_gain": 1, "slack_dorsiflexion_deg": 15}
    backend = sim_backend.create(BackendRequest(subject=0, options=options))
    assert asked == [LandscapeConfig(belt_gain=1.0, slack_dorsiflexion_deg=15.0)]
    backend.set_mode(Mode.UNPOWERED)
    backend.next_breath()
    walker = backend.walker
    assert walker is not None and walker.device is not None
    assert walker.device.config == asked[0].exo
    assert walker.device.config.slack_dorsiflexion_deg == 15.0
    assert sim_backend.walks_of({}).slack_dorsiflexion_deg is None
    assert sim_backend.who_walks(asked[0]) == "tracking person, belt gain 1, strap slack to 15 deg"
    for bad in (-1.0, 31, "short"):
        with pytest.raises(ConfigError, match="slack_dorsiflexion_deg must be"):
            sim_backend.create(BackendRequest(subject=0, options={"slack_dorsiflexion_deg": bad}))
    surrogate.create(BackendRequest(subject=0, options={"slack_dorsiflexion_deg": 20}))
    assert asked[-1].slack_dorsiflexion_deg == 20.0


def test_the_backend_gives_a_setting_to_each_leg_at_its_heel_strike(terrain):
    backend = _noise_free(terrain)
    backend.set_mode(Mode.POWERED, {"onset": 0.4})
    walker = backend.walker
    controller = walker.device.controller
    # The right leg is in a stance when the walker starts (at S = 0.36 for subject 0): the
    # device, switched on from unpowered, leaves that stance unassisted (at once, its valve
    # would open at S = 0.4, before toe off at about 0.59).
    assert walker.person.stance["r"] and controller.phase("r", walker.time) < 0.4
    strikes = len([e for e in walker.events if e.side == "r" and e.kind == "heel_strike"])
    while controller.phase("r", walker.time) < 0.5:
        walker.step()
        assert not walker.device.valves_on[0]
    opened = False
    for _ in range(300):  # 2.4 s: the next stride
        walker.step()
        struck = [e for e in walker.events if e.side == "r" and e.kind == "heel_strike"]
        opened |= len(struck) > strikes and walker.device.valves_on[0]
    assert opened


def test_the_motor_noise_option_puts_a_fluctuating_person_in_the_loop(asked):
    options = {"belt_gain": 1, "slack_dorsiflexion_deg": 15, "motor_noise": 0.005}

    def session(seed):
        backend = sim_backend.create(BackendRequest(subject=0, seed=(seed, 0, 0), options=options))
        backend.set_mode(Mode.UNPOWERED)
        breaths = [backend.next_breath().y for _ in range(3)]
        walker = backend.walker
        assert walker is not None
        return walker.config, breaths

    config, breaths = session(1)
    assert asked[0] == LandscapeConfig(belt_gain=1, slack_dorsiflexion_deg=15, motor_noise=0.005)
    assert config.motor_noise == 0.005 and config.noise_seed > 0
    assert sim_backend.who_walks(asked[0]) == (
        "tracking person, belt gain 1, strap slack to 15 deg, motor noise 0.005"
    )
    # The session's fluctuations come from its seed: again the same, another seed other ones.
    assert session(1) == (config, breaths)
    assert session(2)[0].noise_seed != config.noise_seed
    with pytest.raises(ConfigError, match="motor_noise must be"):
        sim_backend.create(BackendRequest(subject=0, options={"motor_noise": 0.5}))
