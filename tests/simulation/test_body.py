"""The scaled body: Winter's proportions, torque limits, and quiet standing on the force plates."""

import mujoco
import numpy as np
import pytest

from sim import body
from sim.body import Anthropometry, build_model
from sim.forceplate import ForcePlates


@pytest.mark.parametrize("height, mass", [(1.65, 60.0), (1.794, 72.2), (1.95, 88.0)])
def test_segments_follow_winter_table(height: float, mass: float) -> None:
    model = build_model(Anthropometry(height, mass))
    masses = {model.body(i).name: model.body_mass[i] for i in range(model.nbody)}
    assert sum(masses.values()) == pytest.approx(mass, rel=1e-9)
    assert masses["torso"] == pytest.approx(0.678 * mass)
    assert masses["thigh_r"] == pytest.approx(0.100 * mass)
    assert masses["shank_l"] == pytest.approx(0.0465 * mass)
    assert masses["foot_r"] == pytest.approx(0.0145 * mass)
    shank = model.body_pos[model.body("shank_r").id]
    foot = model.body_pos[model.body("foot_r").id]
    assert -shank[2] == pytest.approx(0.245 * height)
    assert -foot[2] == pytest.approx(0.246 * height)
    # Thigh centre of mass 43.3% down the segment.
    assert -model.body_ipos[model.body("thigh_l").id][2] == pytest.approx(0.433 * 0.245 * height)


def test_torque_limits_scale_with_mass() -> None:
    model = build_model(Anthropometry(1.8, 80.0))
    low, high = model.actuator_forcerange[model.actuator("ankle_r").id]
    assert low == pytest.approx(body.TORQUE_LIMITS["ankle"][0] * 80.0)
    assert high == pytest.approx(body.TORQUE_LIMITS["ankle"][1] * 80.0)


def test_exo_moment_arm_is_the_seeds() -> None:
    model = build_model(Anthropometry(1.8, 72.0))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    heel = data.site_xpos[model.site("exo_heel_r").id]
    ankle = data.xpos[model.body("foot_r").id]
    assert ankle[0] - heel[0] == pytest.approx(0.101)


def _stand(model: mujoco.MjModel, seconds: float) -> mujoco.MjData:
    """Stiff PD on every joint about zero angles: a rigid body standing on flat feet."""
    data = mujoco.MjData(model)
    model.actuator_biasprm[:, 1] = -3000.0
    model.actuator_biasprm[:, 2] = -100.0
    mujoco.mj_kinematics(model, data)
    lowest = min(data.geom_xpos[model.geom(n).id][2] for n in ("heel_r", "toe_r"))
    data.qpos[1] = -(lowest - body.CONTACT_RADIUS)
    mujoco.mj_step(model, data, nstep=int(seconds / model.opt.timestep))
    return data


def test_standing_weight_is_carried_by_the_force_plates() -> None:
    size = Anthropometry(1.794, 72.2)
    model = build_model(size)
    data = _stand(model, 2.0)
    plates = ForcePlates(model)
    force = np.array(plates.vertical(data))
    assert force.sum() == pytest.approx(72.2 * 9.81, rel=0.005)
    assert force[0] == pytest.approx(force[1], rel=0.02)
    assert plates.true_contact(model, data).all()
    # The contact has settled: the hip is still and no deeper than a few millimetres of sole.
    assert abs(data.qvel[1]) < 1e-3
    assert np.all(np.abs(data.qpos[3:]) < 0.01)
