"""Rerun recordings of the walker: read back with rerun's reader and held against the physics."""

import numpy as np
import pytest
import rerun as rr

from bilo.backend import Mode
from bilo.breath import BreathSettings
from bilo.cli import main
from bilo.errors import ConfigError
from bilo.rerun_log import open_stream
from sim.backend import PREROLL_S, SimBackend
from sim.body import build_model
from sim.recording import WalkRecorder
from sim.subjects import subject


def test_a_recorded_sim_session_shows_the_walker_on_the_breaths_timeline(
    terrain, tmp_path, read_rrd
):
    person = subject(0)
    backend = SimBackend(
        person, terrain, BreathSettings(person.tau_s, noise_sd=0.0), np.random.default_rng(0)
    )
    rrd = tmp_path / "sim.rrd"
    stream = open_stream(rrd, False, name="sim")
    recorder = backend.record(stream)
    backend.set_mode(Mode.STANDING)
    standing = [backend.next_breath() for _ in range(3)]
    backend.set_mode(Mode.POWERED, {"onset": 0.25})
    walking = [backend.next_breath() for _ in range(12)]
    recorder.flush()
    stream.flush()
    stream.disconnect()
    walker = backend.walker
    assert walker is not None
    got = read_rrd(rrd)
    ticks = round((walker.time - PREROLL_S) / walker.tick_s)
    times, grf = got["/gait/grf/r"]
    # The scalars at 62.5 Hz by default: every second control tick.
    assert len(times) == pytest.approx(ticks / 2, abs=1)
    assert np.diff(times) == pytest.approx(0.016, abs=1e-6)
    # Walking starts on the session's timeline where standing ended, and ends with the breaths.
    assert min(times) == pytest.approx(standing[-1].t_s, abs=0.01)
    assert max(times) == pytest.approx(walking[-1].t_s, abs=0.01)
    assert max(grf) > 0.8 * person.body.mass_kg * 9.81
    valve = np.array(got["/leg/r/valve"][1])
    assert set(valve) == {0.0, 1.0}
    # The valve opens only past the onset: S >= p whenever it is on.
    phase_t, phase = got["/leg/r/phase_S"]
    on_t = np.array(got["/leg/r/valve"][0])[valve == 1.0]
    phase_at = dict(zip(np.round(phase_t, 6), phase, strict=True))
    assert all(phase_at[round(t, 6)] >= 0.25 for t in on_t)
    assert {e.split()[-1] for e in got["/gait/events"][1]} == {"r", "l"}
    # Bodies at about 60 Hz over the walk, posed where the physics had them at the end.
    pose_t, translation = got["/walker/geoms/torso"]
    assert len(pose_t) == pytest.approx((max(times) - min(times)) * 60, rel=0.05)
    mujoco_geom = walker.model.geom("torso").id
    last = translation[int(np.argmax(pose_t))]
    np.testing.assert_allclose(np.ravel(last), walker.data.geom_xpos[mujoco_geom], atol=0.05)
    static = {c.entity_path for c in rr.chunk.RrdReader(rrd).stream() if c.is_static}
    assert {"/walker/geoms/torso", "/walker/geoms/foot_r", "/walker/floor"} <= static


def test_bilo_walk_records_every_tick(tmp_path, read_rrd):
    rrd = tmp_path / "walk.rrd"
    argv = ["walk", "--minutes", "0.1", "--quiet", "--rerun", str(rrd), "--json"]
    argv += ["--rerun-scalar-hz", "125"]
    assert main(argv) == 0
    got = read_rrd(rrd)
    times, _ = got["/metabolics/instantaneous_w_per_kg"]
    # 20 s warm-up and 6 s scored, sampled every 8 ms control tick.
    assert len(times) == pytest.approx(26.0 / 0.008, abs=2)
    assert "/leg/l/ankle_power_w" in got and "/walker/geoms/shank_l" in got


def test_a_lower_scalar_rate_samples_the_same_walk_less_often(tmp_path, read_rrd):
    every, sparse = tmp_path / "every.rrd", tmp_path / "sparse.rrd"
    for rrd, rate in ((every, "125"), (sparse, "25")):
        argv = ["walk", "--minutes", "0.1", "--quiet", "--rerun", str(rrd), "--json"]
        argv += ["--rerun-scalar-hz", rate]
        assert main(argv) == 0
    full, part = read_rrd(every), read_rrd(sparse)
    times, grf = part["/gait/grf/r"]
    # 20 s warm-up and 6 s scored at 25 Hz: every 5th 8 ms control tick.
    assert len(times) == pytest.approx(26.0 * 25, abs=2)
    assert np.diff(times) == pytest.approx(0.04, abs=1e-6)
    # The walker steps in longer calls between samples: the same physics, the same values.
    at = dict(zip(np.round(full["/gait/grf/r"][0], 6), full["/gait/grf/r"][1], strict=True))
    assert [at[t] for t in np.round(times, 6)] == grf
    assert max(grf) > 500.0
    power_t, power = part["/metabolics/instantaneous_w_per_kg"]
    assert len(power_t) == len(times)
    full_power = dict(
        zip(
            np.round(full["/metabolics/instantaneous_w_per_kg"][0], 6),
            full["/metabolics/instantaneous_w_per_kg"][1],
            strict=True,
        )
    )
    assert [full_power[t] for t in np.round(power_t, 6)] == power
    # Poses keep their own rate (60 Hz), at the same instants.
    assert part["/walker/geoms/torso"][0] == full["/walker/geoms/torso"][0]
    assert len(part["/walker/geoms/torso"][0]) == pytest.approx(26.0 * 60, rel=0.01)


def test_walk_recorder_needs_a_walker(tmp_path):
    stream = open_stream(tmp_path / "x.rrd", False, name="x")
    recorder = WalkRecorder(stream, build_model(subject(0).body))
    with pytest.raises(RuntimeError, match="follow"):
        recorder.walk(1)


def test_a_run_records_at_the_rates_it_is_given(terrain, tmp_path, read_rrd):
    person = subject(0)
    backend = SimBackend(
        person, terrain, BreathSettings(person.tau_s, noise_sd=0.0), np.random.default_rng(0)
    )
    with pytest.raises(ConfigError, match=r"unknown rerun rate\(s\) \['pose_hz'\]"):
        backend.record(None, {"pose_hz": 30.0})
    rrd = tmp_path / "rates.rrd"
    stream = open_stream(rrd, False, name="rates")
    recorder = backend.record(stream, {"scalar_hz": 125.0, "body_hz": 20.0})
    backend.set_mode(Mode.POWERED, {"onset": 0.25})
    for _ in range(10):
        backend.next_breath()
    recorder.flush()
    stream.flush()
    stream.disconnect()
    walker = backend.walker
    got = read_rrd(rrd)
    walked = walker.time - PREROLL_S
    ticks = round(walked / walker.tick_s)
    assert len(got["/gait/grf/r"][0]) == pytest.approx(ticks, abs=1)  # every control tick
    assert len(got["/walker/geoms/torso"][0]) == pytest.approx(walked * 20.0, abs=2)
