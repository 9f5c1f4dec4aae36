"""The person's joint work, measured inside every physics step of a control tick.

The person's joints are driven by MuJoCo actuators whose force is an affine PD law evaluated
inside `mj_step` (`Person.attach`): force = ctrl - kp q - kd qdot, with ctrl, kp and kd held
for the tick's `substeps` steps of h = 2 ms. Under the `implicitfast` integrator the damping
part acts on the step's *new* velocity, so the force that does work in step k is

    f_k = F_k - kd (v_{k+1} - v_k)     (F_k: `actuator_force`, evaluated at v_k)

unless F_k sits at the actuator's force limit, where MuJoCo applies the clamped force
explicitly. A hinge moves by q_{k+1} - q_k = h v_{k+1}, so the joint work over the tick is

    W = sum_k f_k h v_{k+1},   and the mean torque  T = sum_k f_k h / (substeps h).

Why not torque times velocity at the tick's start, as this walker once sampled it: with the
person's stiff damping (the swing hip's kd relaxes the leg's velocity in about 3 ms, under
one 8 ms tick) the force varies strongly inside the tick, and `actuator_force` at the tick's
start is the previous tick's last step, computed with the previous commands. That sample put
the person's net joint work at -0.59 W/kg for subject 0 (it must be positive: the joints'
passive damping alone dissipates 0.18); metered, it is +0.31 W/kg, the damping's 0.18 and 0.13
that the contacts and the integrator take (`tests/simulation/test_meter.py`). The joint work
that the metabolic model charges rose with it: the rigid-joint formula from 7.8 to 8.4 W/kg
for subject 0 (30 s after 15 s of walking).

The steps run in a compiled loop (numba) that calls MuJoCo's own `mj_step` through its C
library, so metering costs about 2 us per tick; a Python loop over the steps cost about 20.
"""

import ctypes
from pathlib import Path

import mujoco
import numba
import numpy as np

from bilo.errors import ConfigError

PERSON_ACTUATORS = 6  # hip, knee, ankle; right then left (`Walker.joint_angles`)
FIRST_JOINT_DOF = 3  # after root x, z and pitch


def _library() -> ctypes.CDLL:
    """MuJoCo's C library as the Python bindings load it (the same process-wide copy)."""
    folder = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(folder.glob(pattern))
        if found:
            return ctypes.CDLL(str(found[0]))
    raise ConfigError(f"MuJoCo's C library was not found next to its Python bindings in {folder}")


_MJ_STEP = _library().mj_step
# Pointers are passed as integers (the objects' `_address`): on every supported ABI a pointer
# and a size_t travel the same way.
_MJ_STEP.argtypes = (ctypes.c_size_t, ctypes.c_size_t)
_MJ_STEP.restype = None


# Not cached on disk: numba cannot cache code that calls through a ctypes pointer, so each
# process compiles it once (about 0.5 s), when its first meter is made.
@numba.njit
def _advance(
    model: int,
    data: int,
    steps: int,
    h: float,
    qvel: np.ndarray,
    force: np.ndarray,
    minus_kd: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    start: np.ndarray,
    work: np.ndarray,
    impulse: np.ndarray,
    means: np.ndarray,
) -> None:
    """`steps` calls of mj_step, summing each person joint's work (J) and impulse (N m s), and
    (for steps > 0) their means over the steps into `means`: torques (N m), then powers (W)."""
    n = work.shape[0]
    for j in range(n):
        work[j] = 0.0
        impulse[j] = 0.0
    for _ in range(steps):
        for j in range(n):
            start[j] = qvel[j]
        _MJ_STEP(model, data)
        for j in range(n):
            f = force[j]
            v = qvel[j]
            if low[j] < f < high[j]:
                f += minus_kd[j] * (v - start[j])
            work[j] += f * v * h
            impulse[j] += f * h
    if steps > 0:
        duration = steps * h
        for j in range(n):
            means[0, j] = impulse[j] / duration
            means[1, j] = work[j] / duration


class JointMeter:
    """Steps a model's physics and meters the joints of its first actuators (module docstring).

    Actuator i (i < `actuators`) must be a joint actuator with an affine bias on the hinge of
    degree of freedom `first_dof + i`; the defaults are the walker's person: hip, knee, ankle of
    the right then the left leg. After `advance(n)` (n > 0), `torques` holds the mean joint
    torques over those n steps (N m) and `powers` the mean joint powers (W), rows of `means`.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        actuators: int = PERSON_ACTUATORS,
        first_dof: int = FIRST_JOINT_DOF,
    ) -> None:
        hinge = mujoco.mjtJoint.mjJNT_HINGE
        for i in range(actuators):
            joint = int(model.actuator_trnid[i, 0])
            if (
                model.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_JOINT
                or model.jnt_type[joint] != hinge
                or model.jnt_dofadr[joint] != first_dof + i
            ):
                raise ConfigError(
                    f"actuator {i} must drive the hinge of degree of freedom {first_dof + i}"
                )
        self._model = model
        self._data = data
        self._h = float(model.opt.timestep)
        dofs = slice(first_dof, first_dof + actuators)
        # Views, read at every call: the person rewrites kp and kd in `actuator_biasprm`.
        self._qvel = data.qvel[dofs]
        self._force = data.actuator_force[:actuators]
        self._minus_kd = model.actuator_biasprm[:actuators, 2]
        limited = model.actuator_forcelimited[:actuators].astype(bool)
        span = model.actuator_forcerange[:actuators]
        self._low = np.where(limited, span[:, 0], -np.inf)
        self._high = np.where(limited, span[:, 1], np.inf)
        self._start = np.empty(actuators)
        self.work = np.zeros(actuators)
        self.impulse = np.zeros(actuators)
        self.means = np.zeros((2, actuators))
        self.torques, self.powers = self.means
        # Compiles the kernel here, outside any timed walk; zero steps leave the state alone.
        self.advance(0)

    def advance(self, steps: int) -> None:
        """Run `steps` physics steps (as `mujoco.mj_step(model, data, nstep=steps)`)."""
        _advance(
            self._model._address,
            self._data._address,
            steps,
            self._h,
            self._qvel,
            self._force,
            self._minus_kd,
            self._low,
            self._high,
            self._start,
            self.work,
            self.impulse,
            self.means,
        )
