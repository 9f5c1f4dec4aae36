"""Landscapes: the grid, the smoothing, the cache, and a short measured one."""

import json
import math
from dataclasses import replace
from fnmatch import fnmatch

import numpy as np
import pytest

from bilo.errors import ConfigError, RunError
from bilo.parameters import END, ONSET
from sim import landscape
from sim.exo import ExoConfig
from sim.landscape import Landscape, LandscapeConfig, Surface, SurfaceConfig
from sim.provenance import CacheWarning
from sim.smoothing import SmoothCost, SmoothSurface
from sim.subjects import subject

SHIPPED_SUBJECTS = range(50)
SHIPPED_REFLEX_SUBJECTS = range(16)
# Held on the belt in the shorter strap's device (`experiments/landscapes/README.md`).
BELT_SLACK15 = LandscapeConfig(belt_gain=1, slack_dorsiflexion_deg=15)
SHIPPED_BELT_SLACK15_SUBJECTS = range(16)
# The same with the person's motor noise (`experiments/landscapes/README.md`, "Motor noise").
BELT_SLACK15_NOISE = LandscapeConfig(belt_gain=1, slack_dorsiflexion_deg=15, motor_noise=0.005)


def test_grid_covers_the_mapped_range(tiny_config):
    grid = LandscapeConfig().grid()
    assert grid[0] == 0.13 and grid[-1] == 0.58
    assert grid.size == 19
    np.testing.assert_allclose(np.diff(grid), 0.025, atol=1e-9)
    assert tiny_config.grid().tolist() == [0.13, 0.2425, 0.355, 0.4675, 0.58]


@pytest.mark.parametrize(
    ("field", "value"),
    [("grid_step", 0.001), ("settle_s", -1.0), ("chunks", 1), ("measure_s", 1.0)],
)
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        LandscapeConfig(**{field: value})


def test_smooth_cost_follows_a_smooth_curve_and_finds_its_minimum():
    p = LandscapeConfig().grid()
    true = 3.0 + 8.0 * (p - 0.31) ** 2
    exact = SmoothCost(tuple(p), tuple(true))
    assert exact.minimiser() == pytest.approx(0.31, abs=0.0015)
    # Least 3.0 at 0.31, most 3 + 8 * 0.27^2 = 3.5832 at 0.58 (the spline's smoothing takes
    # about 0.4% off it at the end); (max - min) / min would read 0.194.
    assert exact.depth_fraction() == pytest.approx(0.5832 / 3.5832, rel=0.01)
    noise = np.random.default_rng(0).normal(0.0, 0.005, p.size)
    cost = SmoothCost(tuple(p), tuple(true + noise))
    # Within the noise, the curve is 8 (p - 0.31)^2: 0.005 W/kg moves its minimum by ~0.025.
    assert cost.minimiser() == pytest.approx(0.31, abs=0.03)
    assert cost.interior_minima() == 1
    fine = np.linspace(0.13, 0.58, 200)
    np.testing.assert_allclose(cost(fine), 3.0 + 8.0 * (fine - 0.31) ** 2, atol=0.01)


def test_a_settled_walker_walks_on_as_the_landscapes_point(tiny_config, terrain):
    # What `settled` hands over is the landscape's own walk: scored from `scored_from` in the
    # config's chunks, it gives the measured point to the last bit (no fall there).
    at = dict(zip(terrain.p, zip(terrain.net_w_per_kg, terrain.falls, strict=True), strict=True))
    net, falls = at[0.13]
    assert falls == 0
    walker = landscape.settled(subject(0), tiny_config, 0.13)
    start = landscape.scored_from(tiny_config)
    assert walker.time == pytest.approx(start, abs=1e-6)
    chunk = tiny_config.measure_s / tiny_config.chunks
    means = []
    for k in range(1, tiny_config.chunks + 1):
        walker.metabolics.reset_totals()
        while walker.time < start + k * chunk - 1e-9:
            walker.step()
        means.append(walker.metabolics.net_w_per_kg())
    assert float(np.mean(means)) == net
    assert landscape.scored_from(tiny_config, 0.5) == start + 0.5


def test_code_key_depends_on_the_config(tiny_config):
    assert landscape.code_key(tiny_config) == landscape.code_key(tiny_config)
    assert landscape.code_key(tiny_config) != landscape.code_key(LandscapeConfig())
    # The strap's fit shapes the landscape: the person's own (25 degrees for the tracking
    # person) is a key of its own, apart from the default's None.
    keys = {landscape.code_key(LandscapeConfig(slack_dorsiflexion_deg=s)) for s in (None, 15, 25)}
    assert len(keys) == 3


def test_config_numbers_are_floats_so_one_setting_has_one_key():
    given = LandscapeConfig(
        warmup_s=20, settle_s=60, measure_s=120, belt_gain=1, slack_dorsiflexion_deg=15
    )
    floats = ("warmup_s", "settle_s", "measure_s", "belt_gain", "slack_dorsiflexion_deg")
    assert all(type(getattr(given, name)) is float for name in floats)
    same = LandscapeConfig(belt_gain=1.0, slack_dorsiflexion_deg=15.0)
    assert given == same and landscape.code_key(given) == landscape.code_key(same)
    assert given.exo.slack_dorsiflexion_deg == 15.0 and LandscapeConfig().exo == ExoConfig()


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("slack_dorsiflexion_deg", 31.0, r"slack_dorsiflexion_deg must be in \[0, 30\]"),
        ("slack_dorsiflexion_deg", "long", "slack_dorsiflexion_deg must be a number"),
        ("belt_gain", True, "belt_gain must be a number"),
        ("warmup_s", "1", "warmup_s must be a number"),
    ],
)
def test_bad_numbers_are_refused_by_name(field, value, reason):
    with pytest.raises(ConfigError, match=reason):
        LandscapeConfig(**{field: value})


def test_a_short_landscape_is_measured_cached_and_reloaded(tiny_config, tmp_path):
    person = subject(0)
    assert landscape.find(0, tiny_config, tmp_path) is None
    first = landscape.load(person, tiny_config, tmp_path)
    path = landscape.cached_path(0, landscape.code_key(tiny_config, 0), tmp_path)
    assert path.exists()
    assert Landscape.from_json(json.loads(path.read_text())) == first
    assert landscape.load(person, tiny_config, tmp_path) == first
    assert first.p == tuple(tiny_config.grid())
    # The walker's own cost: a person walking costs several W/kg above standing, at any onset.
    assert all(2.0 < x < 15.0 for x in first.net_w_per_kg)
    assert 2.0 < first.unpowered_net_w_per_kg < 15.0
    assert first.standing_w_per_kg == pytest.approx(1.4)
    assert 1.0 < first.peak_ankle_moment_nm_per_kg < 2.2
    # The device pulls at every onset before toe off (about 0.56 of the stride); at 0.58 its
    # valve's window is empty.
    torque = dict(zip(first.p, first.exo_peak_torque_nm_per_kg, strict=True))
    assert all(0.05 < torque[p] < 1.5 for p in first.p if p < 0.5)
    assert torque[0.58] == 0.0
    truth = first.truth()
    assert 0.13 <= truth.p_optimum <= 0.58
    best = float(truth.net_cost(np.array([truth.p_optimum]))[0])
    assert best <= float(truth.net_cost(np.array(first.p)).min()) + 1e-9


def test_the_reflex_person_walks_landscapes_of_its_own(tiny_config, terrain, reflex_terrain):
    reflex = replace(tiny_config, person="reflex")
    assert landscape.code_key(reflex) != landscape.code_key(tiny_config)
    assert landscape.file_name(3, reflex) == "reflex-subject-0003.json"
    assert landscape.file_name(3, SurfaceConfig(walks=reflex)) == "reflex-surface-0003.json"
    assert landscape.file_name(3, tiny_config) == "subject-0003.json"
    # Each person wears the device fitted to its own gait (`WalkerConfig.fitted_exo`).
    assert (reflex.exo.sizing_dorsiflexion_deg, reflex.exo.slack_dorsiflexion_deg) == (2.0, 17.0)
    assert tiny_config.exo.sizing_dorsiflexion_deg == 15.0
    assert reflex_terrain.p == terrain.p
    assert reflex_terrain.unpowered_net_w_per_kg != terrain.unpowered_net_w_per_kg
    assert 2.0 < reflex_terrain.unpowered_net_w_per_kg < 15.0
    # The reflex person's push-off plantarflexes the ankle from about 0.35 of the stride, where
    # the strap goes slack: its device pulls at the earliest onset only.
    torque = dict(zip(reflex_terrain.p, reflex_terrain.exo_peak_torque_nm_per_kg, strict=True))
    assert torque[0.13] > 0.1
    assert torque[0.4675] == torque[0.58] == 0.0
    with pytest.raises(ConfigError, match="person must be tracking or reflex"):
        LandscapeConfig(person="robot")


REFLEX = LandscapeConfig(person="reflex")


@pytest.mark.parametrize(
    ("config", "subjects"),
    [
        (LandscapeConfig(), SHIPPED_SUBJECTS),
        (SurfaceConfig(), SHIPPED_SUBJECTS),
        (REFLEX, SHIPPED_REFLEX_SUBJECTS),
        (SurfaceConfig(walks=REFLEX), SHIPPED_REFLEX_SUBJECTS),
        (BELT_SLACK15, SHIPPED_BELT_SLACK15_SUBJECTS),
        (BELT_SLACK15_NOISE, SHIPPED_BELT_SLACK15_SUBJECTS),
    ],
    ids=["1-D", "2-D", "reflex 1-D", "reflex 2-D", "belt, slack 15 1-D", "and noise 1-D"],
)
def test_shipped_landscapes_are_current(config, subjects):
    """The package's landscapes and surfaces were computed by the present physics (else CI
    recomputes them)."""
    stale = [
        n for n in subjects if landscape.shipped(n, landscape.code_key(config, n), config) is None
    ]
    assert not stale, (
        f"shipped {type(config).__name__} of subjects {stale} are missing or stale: "
        "run python experiments/landscapes/ship.py (its docstring has each kind's command)"
    )


def test_a_walker_option_off_its_default_names_the_file_and_no_other_kind_matches_it():
    assert landscape.file_name(3, BELT_SLACK15) == "belt1-slack15-subject-0003.json"
    assert (
        landscape.file_name(3, BELT_SLACK15_NOISE) == "belt1-slack15-noise0.005-subject-0003.json"
    )
    walks = LandscapeConfig(activation_s=0.02, slack_dorsiflexion_deg=17.5)
    assert landscape.file_name(12, SurfaceConfig(walks=walks)) == (
        "activation0.02-slack17.5-surface-0012.json"
    )
    # Each kind's files are found by the pattern of its own names (ship.py, rekey.py).
    names = [
        landscape.file_name(3, config)
        for config in (
            LandscapeConfig(),
            REFLEX,
            BELT_SLACK15,
            LandscapeConfig(belt_gain=1),
            BELT_SLACK15_NOISE,
        )
    ]
    patterns = [name.replace("0003", "*") for name in names]
    matches = [[fnmatch(name, pattern) for name in names] for pattern in patterns]
    assert matches == [[i == j for j in range(5)] for i in range(5)]


def test_a_surface_walks_where_the_valve_opens_and_is_unpowered_elsewhere(surface, terrain):
    assert surface.onset == (0.13, 0.355, 0.58) and surface.end == (0.3, 0.475, 0.65)
    cost = np.array(surface.net_w_per_kg)
    torque = np.array(surface.exo_peak_torque_nm_per_kg)
    # End at or before the onset: the valve never opens, the walk is the unpowered one.
    for i, j in ((1, 0), (2, 0), (2, 1)):
        assert cost[i, j] == surface.unpowered_net_w_per_kg and torque[i, j] == 0.0
    # At 0.58 the valve's window to toe off (about 0.56) is empty whatever the end: unpowered
    # walking, the same deterministic walk.
    assert cost[2, 2] == pytest.approx(surface.unpowered_net_w_per_kg, rel=1e-9)
    # An end after toe off changes nothing: the onset landscape's walks at the same onsets.
    one = dict(zip(terrain.p, terrain.net_w_per_kg, strict=True))
    assert cost[0, 2] == pytest.approx(one[0.13], rel=1e-9)
    # The device pulls where its window is open.
    assert torque[0, 1] > 0.3 and torque[0, 2] > 0.3
    # Under these short walks one point falls once and stands on its second walk (a later
    # switch-on): every point has a cost, and the fall is on record.
    assert np.isfinite(cost).all() and np.array(surface.falls).max() <= landscape.RETRIES
    assert surface.unpowered_falls == 0
    back = Surface.from_json(json.loads(json.dumps(surface.to_json())))
    assert back == surface


def test_a_point_where_every_walk_fell_is_null_and_left_out(surface):
    net = [list(row) for row in surface.net_w_per_kg]
    net[0][1] = math.nan
    holed = replace(surface, net_w_per_kg=tuple(tuple(row) for row in net))
    record = holed.to_json()
    assert record["net_w_per_kg"][0][1] is None
    again = Surface.from_json(json.loads(json.dumps(record)))
    assert math.isnan(again.net_w_per_kg[0][1])
    assert np.isfinite(again.smooth()([[0.13, 0.475]])).all()


def test_smooth_surface_follows_a_bowl_through_a_hole():
    x = np.round(np.linspace(0.13, 0.58, 7), 6)
    y = np.round(np.linspace(0.30, 0.65, 8), 6)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    true = 8.0 + 3.0 * (gx - 0.2) ** 2 + 10.0 * (gy - 0.55) ** 2
    noisy = true + np.random.default_rng(0).normal(0.0, 0.05, true.shape)
    noisy[0, 2] = math.nan
    smooth = SmoothSurface((tuple(x), tuple(y)), noisy, np.full(true.shape, 0.05), (ONSET, END))
    # The discrepancy principle: residuals as large as the noise, no larger.
    fitted = smooth(np.column_stack([gx.ravel(), gy.ravel()])).reshape(true.shape)
    valid = np.isfinite(noisy)
    assert np.sqrt(np.mean((fitted - noisy)[valid] ** 2)) == pytest.approx(0.05, rel=0.05)
    assert fitted[0, 2] == pytest.approx(true[0, 2], abs=0.1)
    onset, end = smooth.minimiser()
    assert abs(onset - 0.2) < 0.03 and abs(end - 0.55) < 0.02


def test_a_corrupt_cached_landscape_is_computed_again_and_overwritten(
    monkeypatch, tiny_config, terrain, tmp_path
):
    computed = []

    def compute(subject, config, key, progress):
        computed.append(subject.number)
        return terrain

    monkeypatch.setattr(landscape, "compute", compute)
    path = landscape.cached_path(0, landscape.code_key(tiny_config, 0), tmp_path, tiny_config)
    path.parent.mkdir(parents=True)
    # A write cut short (a full disk), and a file of the right JSON but not a landscape.
    for text in ('{"p": [0.13, 0.2', '{"p": []}'):
        path.write_text(text)
        with pytest.warns(CacheWarning, match="cannot read the cached file .*computing it again"):
            assert landscape.find(0, tiny_config, tmp_path) is None
        with pytest.warns(CacheWarning):
            assert landscape.load(subject(0), tiny_config, tmp_path) == terrain
        assert Landscape.from_json(json.loads(path.read_text())) == terrain
    assert computed == [0, 0]
    assert landscape.find(0, tiny_config, tmp_path) == terrain
    assert [f.name for f in path.parent.iterdir()] == [path.name]


def test_a_landscape_that_cannot_be_cached_is_still_used(
    monkeypatch, tiny_config, terrain, tmp_path
):
    monkeypatch.setattr(landscape, "compute", lambda subject, config, key, progress: terrain)
    # The cache folder is a file: nothing can be written below it.
    blocked = tmp_path / "cache"
    blocked.write_text("")
    with pytest.warns(CacheWarning, match="cannot cache .*going on without the cache"):
        assert landscape.load(subject(0), tiny_config, blocked) == terrain


def test_a_fallen_point_is_walked_again_but_an_unpowered_walk_once(monkeypatch, tiny_config):
    shifts = []

    def falls(subject, config, p, end, shift_s):
        shifts.append(shift_s)
        raise landscape.Fell

    monkeypatch.setattr(landscape, "_walk_once", falls)
    point = landscape._walk(subject(0), tiny_config, 0.3)
    assert math.isnan(point.net) and point.falls == landscape.RETRIES + 1
    assert shifts == [k * landscape.RETRY_SHIFT_S for k in range(landscape.RETRIES + 1)]
    shifts.clear()
    # Unpowered, a later start only walks the same walk longer, to the same fall.
    with pytest.raises(RunError, match="subject 0 fell in its unpowered walk"):
        landscape._walk(subject(0), tiny_config, None)
    assert shifts == [0.0]
