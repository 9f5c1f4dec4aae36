"""The joint meter: exact work of PD actuators inside implicit physics steps (`sim.meter`)."""

import copy

import mujoco
import numpy as np
import pytest

from bilo.errors import ConfigError
from sim.meter import JointMeter
from sim.subjects import subject
from sim.walker import Walker

PENDULUM = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 0">
    <flag energy="enable"/>
  </option>
  <worldbody>
    <body pos="0 0 1">
      <joint name="swing" type="hinge" axis="0 1 0" damping="0.3"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" mass="2"/>
    </body>
  </worldbody>
  <actuator>
    <general joint="swing" gaintype="fixed" gainprm="1" biastype="affine" biasprm="0 -40 -6"
             forcelimited="true" forcerange="-4 4"/>
  </actuator>
</mujoco>
"""


def _energy(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy.sum())


def test_the_actuator_work_balances_the_rotors_energy_and_its_damping() -> None:
    """Over 2 s of a driven rotor (no gravity, whose potential the integrator keeps only to
    first order), clamped at its force limit part of the time: actuator work = change of
    kinetic energy + what the joint's passive damping and the integrator dissipated."""
    model = mujoco.MjModel.from_xml_string(PENDULUM)
    data = mujoco.MjData(model)
    data.qpos[0] = 1.0
    mujoco.mj_forward(model, data)
    meter = JointMeter(model, data, actuators=1, first_dof=0)
    start = _energy(model, data)
    work = dissipated = 0.0
    clamped = 0
    for step in range(1000):
        data.ctrl[0] = 30.0 * np.sin(0.0125 * step)
        before = float(data.qvel[0])
        meter.advance(1)
        work += meter.work[0]
        # The damping acts on the step's new velocity (implicit integration), and the
        # integrator itself takes M dv^2 / 2 a step: forces do work on the new velocity, the
        # kinetic energy changes with the mean of old and new.
        inertia = float(data.M[0])
        dissipated += 0.3 * data.qvel[0] ** 2 * model.opt.timestep
        dissipated += 0.5 * inertia * (data.qvel[0] - before) ** 2
        clamped += abs(meter.torques[0]) == 4.0
    change = _energy(model, data) - start
    assert abs(work) > 1.0
    assert work == pytest.approx(change + dissipated, rel=1e-9)
    assert clamped > 50  # the force limit was met, and the balance still holds


def _reference_tick(model: mujoco.MjModel, data: mujoco.MjData, steps: int) -> np.ndarray:
    """The meter's sums, one mj_step at a time in Python: work then impulse per joint."""
    out = np.zeros(12)
    low, high = model.actuator_forcerange[:6, 0], model.actuator_forcerange[:6, 1]
    for _ in range(steps):
        start = data.qvel[3:9].copy()
        mujoco.mj_step(model, data)
        force = data.actuator_force[:6].copy()
        free = (force > low) & (force < high)
        force[free] += model.actuator_biasprm[:6, 2][free] * (data.qvel[3:9] - start)[free]
        out[:6] += force * data.qvel[3:9] * model.opt.timestep
        out[6:] += force * model.opt.timestep
    return out


def test_the_walker_meters_its_ticks_as_a_step_by_step_reference_does() -> None:
    walker = Walker(subject(0))
    walker.step(500)
    model, data = walker.model, walker.data
    twin = copy.copy(data)
    ticks = walker.config.ticks
    for _ in range(50):
        twin.ctrl[:] = data.ctrl
        walker.meter.advance(ticks)
        expected = _reference_tick(model, twin, ticks)
        assert np.array_equal(twin.qpos, data.qpos)
        np.testing.assert_allclose(walker.meter.work, expected[:6], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(walker.meter.impulse, expected[6:], rtol=1e-12, atol=1e-12)


def test_the_walkers_joints_do_the_work_that_damping_and_contacts_dissipate() -> None:
    """Level walking: the person's net joint work, less the body's change of mechanical energy,
    is what the joints' passive damping, the contacts and the integrator dissipate. So it
    exceeds the damping's share (0.18 W/kg for subject 0), by 0.13 in 2026-12 measurements.
    Sampling torque times velocity at the ticks' starts once gave -0.59 W/kg (`sim.meter`)."""
    walker = Walker(subject(0))
    walker.step(int(5.0 / walker.tick_s))
    model, data = walker.model, walker.data
    model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    mujoco.mj_forward(model, data)
    start = _energy(model, data)
    # Long enough that the energy's swing within a stride (about 0.5 J/kg) counts little.
    seconds = 20.0
    net = 0.0
    dissipated = 0.0
    damping = model.dof_damping[3:9]
    for _ in range(int(seconds / walker.tick_s)):
        walker.step()
        net += float(walker.meter.work.sum())
        # The damping's loss at the tick's end velocity: within a few % of the steps' own.
        dissipated += float((damping * data.qvel[3:9] ** 2).sum()) * walker.tick_s
    assert not walker.fell
    mass = walker.subject.body.mass_kg
    rate = (net - (_energy(model, data) - start)) / seconds / mass
    loss = dissipated / seconds / mass
    assert loss > 0.1
    assert 0.95 * loss < rate < loss + 0.3


def test_a_meter_needs_joint_actuators_on_its_hinges() -> None:
    walker = Walker(subject(0))
    with pytest.raises(ConfigError, match="degree of freedom 4"):
        JointMeter(walker.model, walker.data, actuators=6, first_dof=4)
