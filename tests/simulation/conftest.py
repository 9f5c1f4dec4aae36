"""Fixtures of the simulation tests."""

from dataclasses import replace

import pytest

from sim import landscape
from sim.landscape import Landscape, LandscapeConfig, Surface, SurfaceConfig
from sim.subjects import subject


@pytest.fixture(scope="session")
def tiny_config() -> LandscapeConfig:
    """Five onsets, short walks: a landscape of the real walker in about a second of wall time."""
    return LandscapeConfig(grid_step=0.1125, warmup_s=8.0, settle_s=4.0, measure_s=12.0, chunks=2)


@pytest.fixture(scope="session")
def terrain(tiny_config, tmp_path_factory) -> Landscape:
    """Subject 0's landscape under `tiny_config`, measured once per test session."""
    return landscape.load(subject(0), tiny_config, tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="session")
def tiny_surface_config(tiny_config) -> SurfaceConfig:
    """Three onsets by three ends, walked as `tiny_config`."""
    return SurfaceConfig(onset_step=0.225, end_step=0.175, walks=tiny_config)


@pytest.fixture(scope="session")
def surface(tiny_surface_config, tmp_path_factory) -> Surface:
    """Subject 0's surface under `tiny_surface_config`, measured once per test session."""
    cache = tmp_path_factory.mktemp("surface-cache")
    return landscape.load_surface(subject(0), tiny_surface_config, cache)


@pytest.fixture(scope="session")
def reflex_terrain(tiny_config, tmp_path_factory) -> Landscape:
    """Subject 0's landscape under `tiny_config` walked by the reflex person."""
    config = replace(tiny_config, person="reflex")
    return landscape.load(subject(0), config, tmp_path_factory.mktemp("reflex-cache"))
