"""Route (b) of issue 3: a reflex-driven neuromuscular person (Geyer and Herr 2010).

Seven Hill-type muscle-tendon units per leg (soleus SOL, tibialis anterior TA, gastrocnemius GAS,
vasti VAS, hamstrings HAM, gluteals GLU, hip flexors HFL) with compliant tendons drive the hips,
knees and ankles; their stimulations come from the reflex laws of H. Geyer and H. Herr, "A
muscle-reflex model that encodes principles of legged mechanics produces human walking dynamics
and muscle activities", IEEE Trans Neural Syst Rehabil Eng 18:263-273 (2010), with neural delays.

Muscle-tendon unit (Geyer, Seyfarth and Blickhan 2003, Proc R Soc B 270:2173-2183):

* contractile element force  F_ce = a F_max f_l(l_ce) f_v(v_ce), with
  f_l = exp(c |(l_ce - l_opt) / (w l_opt)|^3), w = 0.56, c = ln 0.05, and the Hill-type
  f_v = (v_max - v) / (v_max + K v) for shortening (v < 0, v_max < 0, K = 5),
  f_v = N + (N - 1) (v_max + v) / (7.56 K v - v_max) for lengthening (N = 1.5);
* series elastic element (the tendon)  F_se = F_max (eps / eps_ref)^2 for eps > 0, eps_ref = 0.04;
* massless fibres: F_ce = F_se, solved for v_ce and integrated for l_ce;
* activation  da/dt = (S - a) / tau_a, tau_a = 10 ms; stimulations clamped to [0.01, 1].

Geometry: at the ankle and knee the moment arm is r(theta) = r0 cos(theta - theta_max), at the
hip it is constant; the unit's length changes by rho r d(theta) (rho: pennation and compliance of
the paths). The muscle constants are Geyer and Herr's Table I for an 80 kg, 1.80 m person,
scaled here with body mass (forces) and height (lengths and moment arms).

Metabolic cost: `fibre_power` gives the fibres' mechanical power, summed apart over the fibres
that shorten and those that lengthen (`Muscles.power` has each fibre's), which `sim.metabolics`
charges at the efficiencies of positive and negative muscle work, so that the tendons store and
return energy at no cost. `heat_j` accumulates the muscles' activation and maintenance heat,
1.28 %FT + 25 W per kg of muscle at full activation (Umberger, Gerritsen and Martin 2003, Comput
Methods Biomech Biomed Engin 6:99-111; 50% fast fibres) times that model's aerobic factor 1.5,
proportional to activation (Bhargava, Pandy and Anderson 2004, J Biomech 37:81-88), with muscle
mass = F_max / sigma * l_opt * density (sigma = 0.25 MPa, density 1059.7 kg/m^3, Umberger et
al. 2003). It is not added to the metabolic figure, whose efficiencies already include the heat
of working muscle; the gain search uses it as an effort measure, without which co-contraction
(isometric, so free of work) would cost nothing.
"""

import math
from dataclasses import astuple, dataclass, fields

import numba
import numpy as np

from bilo.validation import check_range
from sim.forceplate import GaitEvent
from sim.person import BELT_SPEED_MPS

DEG = math.pi / 180.0
GRAVITY = 9.81
REFERENCE_MASS_KG = 80.0
REFERENCE_HEIGHT_M = 1.80
MUSCLES = ("SOL", "TA", "GAS", "VAS", "HAM", "GLU", "HFL")
SOL, TA, GAS, VAS, HAM, GLU, HFL = range(7)
# (F_max N, v_max l_opt/s, l_opt m, l_slack m): Geyer and Herr 2010, Table I.
UNITS = {
    "SOL": (4000.0, 6.0, 0.04, 0.26),
    "TA": (800.0, 12.0, 0.06, 0.24),
    "GAS": (1500.0, 12.0, 0.05, 0.40),
    "VAS": (6000.0, 12.0, 0.08, 0.23),
    "HAM": (3000.0, 12.0, 0.10, 0.31),
    "GLU": (1500.0, 12.0, 0.11, 0.13),
    "HFL": (2000.0, 12.0, 0.11, 0.10),
}
# Paths, per muscle and joint (0 hip, 1 knee, 2 ankle): (direction, r0 m, theta_max deg or None
# for a constant arm, theta_ref deg, rho). Direction +1: the muscle's tension turns the joint
# towards positive angles (hip flexion, knee flexion, ankle dorsiflexion). Angles are this model's
# (Geyer and Herr's phi converted: hip and knee theta = 180 - phi, ankle theta = 90 - phi).
PATHS = {
    "SOL": ((2, -1, 0.05, -20.0, 10.0, 0.5),),
    "TA": ((2, +1, 0.04, 10.0, -20.0, 0.7),),
    "GAS": ((2, -1, 0.05, -20.0, 10.0, 0.7), (1, +1, 0.05, 40.0, 15.0, 0.7)),
    "VAS": ((1, -1, 0.06, 15.0, 55.0, 0.7),),
    "HAM": ((1, +1, 0.05, None, 0.0, 0.7), (0, -1, 0.08, None, 25.0, 0.7)),
    "GLU": ((0, -1, 0.10, None, 30.0, 0.5),),
    "HFL": ((0, +1, 0.10, None, 0.0, 0.5),),
}
W_FL = 0.56
C_FL = math.log(0.05)
K_FV = 5.0
N_FV = 1.5
EPS_REF = 0.04
TAU_ACT_S = 0.01
MIN_STIM = 0.01
NEWTON_ITERATIONS = 4
# Neural delays one way (Geyer and Herr 2010): hip 5 ms, knee 10 ms, ankle 20 ms.
DELAY_S = {"hip": 0.005, "knee": 0.010, "ankle": 0.020}
MAINTENANCE_W_PER_KG = (1.28 * 50.0 + 25.0) * 1.5
SPECIFIC_TENSION_PA = 0.25e6
MUSCLE_DENSITY = 1059.7


@dataclass(frozen=True)
class ReflexGains:
    """Reflex gains and offsets, shared by all subjects.

    The laws are Geyer and Herr's (2010); the defaults are the CMA-ES search's result from their
    published values (`experiments/reflex_search/`, whose `GEYER_HERR` holds those). `pre_*` are
    the pre-stimulations; force feedback gains are per unit of the muscle's F_max and length
    feedback gains per l_opt above the offset `*_loff` (in l_opt); `knee_k` inhibits the vasti
    below `knee_off_deg` of knee flexion while extending; `k_bw` inhibits the trailing leg's vasti
    by the other leg's load (body weights) and `delta_s` shifts its hip flexors and gluteals in
    double support; the trunk's balance (`trunk_kp` per rad, `trunk_kd` per rad/s about a lean
    of `trunk_ref_deg`) drives the stance hip muscles in proportion to the leg's load; in swing,
    `k_lean` adds the trunk's lean to the hip flexors' stimulation.
    """

    pre_sol: float = 0.0345
    pre_ta: float = 0.333
    pre_gas: float = 0.0017
    pre_vas: float = 0.0105
    pre_ham: float = 0.0294
    pre_glu: float = 0.0056
    pre_hfl: float = 0.0063
    g_sol: float = 6.7989
    g_sol_ta: float = 1.123
    g_ta: float = 1.3345
    ta_loff: float = 0.6471
    g_gas: float = 0.2275
    g_vas: float = 3.4316
    knee_k: float = 1.3264
    knee_off_deg: float = -11.1056
    k_bw: float = 3.0953
    delta_s: float = 1.679
    trunk_kp: float = 3.0186
    trunk_kd: float = 0.909
    trunk_ref_deg: float = 0.0
    g_hfl: float = 0.2835
    hfl_loff: float = 1.5509
    g_ham_hfl: float = 12.5725
    ham_loff: float = 1.4463
    k_lean: float = 0.4781
    g_ham: float = 0.5011
    g_glu: float = 1.8302

    def __post_init__(self) -> None:
        for f in fields(self):
            bound = 45.0 if f.name.endswith("_deg") else 20.0
            check_range(
                f.name, getattr(self, f.name), -bound if f.name.endswith("_deg") else 0.0, bound
            )


def _row(table: str, index: int, doc: str) -> property:
    return property(lambda self: getattr(self, table)[index], doc=doc)


class Muscles:
    """The 14 muscle-tendon units of both legs: constants and state as arrays over units.

    The maths runs in compiled kernels (numba) because at 4 ms ticks the walker spent most of
    its time here: numpy on 14-element arrays is all call overhead (about 0.2 ms per tick, ten
    times the tick's two physics steps); compiled, a few microseconds. The constants and the
    state are the rows of two arrays, `constants` and `state`, each passed to a kernel as one
    argument (numba's dispatcher takes about 70 ns per argument and call); the named accessors
    are views of those rows, read-only so that no assignment detaches one from the kernels.
    """

    rest_length = _row(
        "constants", 0, "Unit length with the fibre at l_opt and the tendon slack, m."
    )
    l_opt = _row("constants", 1, "Optimal fibre length, m.")
    l_slack = _row("constants", 2, "Tendon slack length, m.")
    f_max = _row("constants", 3, "Maximum isometric force, N.")
    v_max = _row("constants", 4, "Maximum shortening velocity, m/s (negative).")
    mass = _row("constants", 5, "Muscle mass, kg.")
    activation = _row("state", 0, "Activation, 0.01-1.")
    l_ce = _row("state", 1, "Fibre length, m.")
    v_ce = _row("state", 2, "Fibre velocity over the last step, m/s (negative shortening).")
    force = _row("state", 3, "Tendon force, N.")
    power = _row(
        "state",
        4,
        "Each fibre's mechanical power over the last step, W (positive shortening under load).",
    )

    def __init__(self, mass_kg: float, height_m: float) -> None:
        size = height_m / REFERENCE_HEIGHT_M
        n = len(MUSCLES)
        units = np.array([UNITS[m] for m in MUSCLES])
        # Geyer and Herr shorten the paths' length changes by rho (pennation, path compliance)
        # but not the moment arms, which breaks virtual work: the fibres would do less work than
        # the joints. Dividing the unit's lengths by rho instead keeps every normalized length,
        # strain and velocity of their model while the moment arm maps both force and motion.
        rho = np.array([PATHS[m][0][-1] for m in MUSCLES])
        self.constants = np.empty((6, 2 * n))
        self.constants[3] = np.tile(units[:, 0] * mass_kg / REFERENCE_MASS_KG, 2)
        self.constants[1] = np.tile(units[:, 2] * size / rho, 2)
        self.constants[2] = np.tile(units[:, 3] * size / rho, 2)
        self.constants[0] = self.l_opt + self.l_slack
        self.constants[4] = -np.tile(units[:, 1], 2) * self.l_opt
        fibre = np.tile(units[:, 2] * size, 2)
        self.constants[5] = self.f_max / SPECIFIC_TENSION_PA * fibre * MUSCLE_DENSITY
        # Per unit and joint (rows): unit, joint, direction, r0, theta_max (nan: constant arm),
        # theta_ref.
        terms = []
        for leg in range(2):
            for i, name in enumerate(MUSCLES):
                for joint, direction, r0, t_max, t_ref, _ in PATHS[name]:
                    terms.append(
                        (
                            leg * n + i,
                            3 * leg + joint,
                            direction,
                            r0 * size,
                            math.nan if t_max is None else t_max * DEG,
                            t_ref * DEG,
                        )
                    )
        self.terms = np.array(terms, dtype=float)
        self.state = np.zeros((5, 2 * n))
        self.state[0] = MIN_STIM
        self.state[1] = self.l_opt

    def lengths_and_arms(self, angles: list[float]) -> tuple[np.ndarray, np.ndarray]:
        """Unit lengths (m) and signed moment arms (units x 6 joints, m) at joint `angles`."""
        length = np.empty(len(self.l_opt))
        arms = np.empty((len(length), 6))
        _geometry(np.asarray(angles, dtype=float), self.terms, self.rest_length, length, arms)
        return length, arms

    def settle(self, l_mtc: np.ndarray) -> None:
        """Start with every tendon just taut (at its slack length, carrying no force yet)."""
        _settle(l_mtc, self.l_opt, self.l_slack, self.l_ce)

    def step(
        self,
        dt: float,
        stimulation: np.ndarray,
        l_mtc: np.ndarray,
        iterations: int = NEWTON_ITERATIONS,
    ) -> np.ndarray:
        """Advance activation and fibre length by `dt` at unit lengths `l_mtc`; tendon forces.

        The fibre length is integrated implicitly (backward Euler): the new length is the root
        of F_se(l) = a F_max f_l f_v((l - l_old) / dt), found by Newton's method on this
        monotone function. An explicit step overshoots when a slack tendon lets the fibre
        shorten at v_max, and the stiff tendon then rings with large spurious fibre work.
        """
        _step_units(
            dt, np.asarray(stimulation, dtype=float), l_mtc, iterations, self.constants, self.state
        )
        return self.force


@numba.njit(cache=True)
def _force_velocity(v: float, v_max: float) -> tuple[float, float]:
    """Hill's f_v and its slope d f_v / d v (module docstring; v_max < 0, v < 0 shortening)."""
    if v < 0.0:
        den = v_max + K_FV * v
        return (v_max - v) / den, -v_max * (1.0 + K_FV) / (den * den)
    den = 7.56 * K_FV * v - v_max
    return (
        N_FV + (N_FV - 1.0) * (v_max + v) / den,
        -(N_FV - 1.0) * v_max * (1.0 + 7.56 * K_FV) / (den * den),
    )


@numba.njit(cache=True)
def _geometry(
    angles: np.ndarray, terms: np.ndarray, rest: np.ndarray, length: np.ndarray, arms: np.ndarray
) -> None:
    """Fill each unit's length and signed moment arms at joint `angles` (`Muscles.terms`)."""
    length[:] = rest
    arms[:] = 0.0
    for k in range(terms.shape[0]):
        unit, joint = int(terms[k, 0]), int(terms[k, 1])
        direction, r0, t_max, t_ref = terms[k, 2], terms[k, 3], terms[k, 4], terms[k, 5]
        theta = angles[joint]
        if math.isnan(t_max):
            arm = r0
            change = r0 * (theta - t_ref)
        else:
            arm = r0 * math.cos(theta - t_max)
            change = r0 * (math.sin(theta - t_max) - math.sin(t_ref - t_max))
        # Moving the joint the way the muscle pulls shortens it.
        length[unit] -= direction * change
        arms[unit, joint] = direction * arm


@numba.njit(cache=True)
def _settle(l_mtc: np.ndarray, l_opt: np.ndarray, l_slack: np.ndarray, l_ce: np.ndarray) -> None:
    for i in range(len(l_ce)):
        l_ce[i] = min(max(l_mtc[i] - l_slack[i], 0.5 * l_opt[i]), 1.5 * l_opt[i])


@numba.njit(cache=True)
def _step_units(
    dt: float,
    stimulation: np.ndarray,
    l_mtc: np.ndarray,
    iterations: int,
    constants: np.ndarray,
    state: np.ndarray,
) -> None:
    """`Muscles.step` on `Muscles.state`, in place."""
    l_opt, l_slack, f_max, v_max = constants[1], constants[2], constants[3], constants[4]
    activation, l_ce, v_ce, force, power = state[0], state[1], state[2], state[3], state[4]
    follow = 1.0 - math.exp(-dt / TAU_ACT_S)
    for i in range(len(l_ce)):
        activation[i] += (min(max(stimulation[i], MIN_STIM), 1.0) - activation[i]) * follow
        old = l_ce[i]
        f_l = math.exp(C_FL * abs((old - l_opt[i]) / (W_FL * l_opt[i])) ** 3)
        iso = activation[i] * f_max[i] * f_l
        # The root lies between the lengths reached at v_max shortening and at |v_max|
        # lengthening; the residual falls with the length, so each iterate narrows the bracket
        # and a Newton step that leaves it is replaced by bisection. From the isometric guess,
        # four iterations agree with a converged solution to within 0.5% of F_max under
        # walking-like stimulations (tests/simulation/test_reflex.py).
        low, high = old + v_max[i] * dt, old - v_max[i] * dt
        length = old
        scale = f_max[i] / (EPS_REF * EPS_REF * l_slack[i] * l_slack[i])
        for _ in range(iterations):
            stretch = max(l_mtc[i] - length - l_slack[i], 0.0)
            f_v, slope = _force_velocity((length - old) / dt, v_max[i])
            residual = scale * stretch * stretch - iso * f_v
            if residual > 0.0:
                low = length
            else:
                high = length
            newton = length + residual / (2.0 * scale * stretch + iso * slope / dt)
            length = newton if low <= newton <= high else 0.5 * (low + high)
        length = min(max(length, 0.4 * l_opt[i]), 1.6 * l_opt[i])
        v_ce[i] = (length - old) / dt
        l_ce[i] = length
        stretch = max(l_mtc[i] - length - l_slack[i], 0.0)
        force[i] = scale * stretch * stretch
        power[i] = -force[i] * v_ce[i]


class ReflexPerson:
    """Route (b): muscles with compliant tendons under Geyer and Herr's reflexes.

    Implements `sim.person.Person`. Each control tick the muscles advance by the tick, their
    tendon forces become joint torques, and within the tick the torque follows the joints through
    the tendons' stiffness (an affine law evaluated inside every physics step). The tick's maths
    is one compiled kernel, `_reflex_tick`; the gait events' bookkeeping stays here.
    """

    def __init__(
        self,
        mass_kg: float,
        height_m: float,
        stride_time_s: float,
        tick_s: float,
        gains: ReflexGains | None = None,
        target_speed_mps: float = BELT_SPEED_MPS,
    ) -> None:
        self.gains = gains or ReflexGains()
        self._gains = np.array([astuple(self.gains)], dtype=GAINS_DTYPE)
        self.weight = mass_kg * GRAVITY
        self.target_speed = target_speed_mps
        self.nominal_stride = stride_time_s
        self.tick = tick_s
        self.muscles = Muscles(mass_kg, height_m)
        n = 2 * len(MUSCLES)
        # Delays in whole ticks, in the order the kernel reads them: ankle, knee, hip.
        self._delays = np.array(
            [round(DELAY_S[k] / tick_s) for k in ("ankle", "knee", "hip")], dtype=np.int64
        )
        # Normalized fibre forces and lengths of the last ticks, a ring buffer the delays read.
        self._history = np.zeros((2, int(self._delays.max()) + 1, n))
        self._head = np.zeros(1, dtype=np.int64)
        self._length = np.empty(n)
        self._arms = np.empty((n, 6))
        self._stim = np.empty(n)
        self._fibre_power = (0.0, 0.0)
        self.attach(np.zeros(6), np.zeros((6, 10)))
        self.reset(0.0)
        # One tick compiles the kernel, or loads it from numba's cache, here rather than inside
        # a walk's first, timed tick; `reset` then clears what it left.
        self.control(0.0, np.zeros(9), np.zeros(9), (0.0, 0.0), [], (0.0, 0.0))
        self.reset(0.0)

    @property
    def trunk_lean_rad(self) -> float:
        return self.gains.trunk_ref_deg * DEG

    def reset(self, time: float) -> None:
        self.stance = {"r": True, "l": True}
        self.last_hs = {"r": time, "l": time - 0.5 * self.nominal_stride}
        self.stride_time = self.nominal_stride
        self._history[:] = 0.0
        self._head[0] = 0
        self._started = False
        self.heat_j = 0.0
        self._fibre_power = (0.0, 0.0)
        self._ctrl[:6] = 0.0
        self._biasprm[:6, 1] = 0.0
        self.muscles.activation[:] = MIN_STIM
        self.muscles.force[:] = 0.0
        self.muscles.v_ce[:] = 0.0
        self.muscles.power[:] = 0.0

    def attach(self, ctrl: np.ndarray, biasprm: np.ndarray) -> None:
        self._ctrl = ctrl
        self._biasprm = biasprm
        # No damping: within a tick the torque follows the joints through the tendons only.
        biasprm[:6, 2] = 0.0
        m = self.muscles
        # The kernel's arguments that stay the same objects from tick to tick (arrays it
        # updates in place), gathered once: looking them up each tick cost a microsecond.
        self._kernel_args = (
            self._gains,
            self.weight,
            self.tick,
            self._delays,
            self._history,
            self._head,
            m.terms,
            m.constants,
            m.state,
            self._length,
            self._arms,
            self._stim,
            ctrl,
            biasprm,
        )

    def fibre_power(self) -> tuple[float, float]:
        return self._fibre_power

    def phase(self, side: str, time: float) -> float:
        return min((time - self.last_hs[side]) / self.stride_time, 0.999)

    def control(
        self,
        time: float,
        qpos: np.ndarray,
        qvel: np.ndarray,
        grf: tuple[float, float],
        events: list[GaitEvent],
        exo_torque: tuple[float, float],
    ) -> None:
        # `exo_torque` is not read: the device reaches this person through the physics only.
        for event in events:
            if event.kind == "heel_strike":
                stride = event.time - self.last_hs[event.side]
                if 0.6 < stride < 2.0:
                    self.stride_time = stride
                self.last_hs[event.side] = event.time
                self.stance[event.side] = True
            else:
                self.stance[event.side] = False
        stance = self.stance
        right, left = stance["r"], stance["l"]
        # In double support the leg that landed first is the trailing one.
        last_r, last_l = self.last_hs["r"], self.last_hs["l"]
        heat, positive, negative = _reflex_tick(
            qpos,
            qvel,
            grf[0],
            grf[1],
            right,
            left,
            right and left and last_r < last_l,
            right and left and last_l < last_r,
            not self._started,
            *self._kernel_args,
        )
        self._started = True
        self._fibre_power = (positive, negative)
        self.heat_j += heat * self.tick


GAINS_DTYPE = np.dtype([(f.name, np.float64) for f in fields(ReflexGains)])


@numba.njit(cache=True)
def _reflex_tick(
    qpos: np.ndarray,
    qvel: np.ndarray,
    grf_r: float,
    grf_l: float,
    stance_r: bool,
    stance_l: bool,
    trailing_r: bool,
    trailing_l: bool,
    settle: bool,
    gains: np.ndarray,
    weight: float,
    dt: float,
    delays: np.ndarray,
    history: np.ndarray,
    head: np.ndarray,
    terms: np.ndarray,
    constants: np.ndarray,
    state: np.ndarray,
    length: np.ndarray,
    arms: np.ndarray,
    stim: np.ndarray,
    ctrl: np.ndarray,
    biasprm: np.ndarray,
) -> tuple[float, float, float]:
    """One control tick of `ReflexPerson`: reflexes, muscles, torques.

    Writes the joints' affine torque law into `ctrl` (the torque at zero angle) and column 1 of
    `biasprm` (d(torque)/d(angle) = -sum k r^2 from the tendons' stiffness k at fixed fibre
    lengths). Returns the heat rate and the fibres' positive and negative power, W.
    """
    g = gains[0]
    rest, l_opt, l_slack, f_max, mass = (
        constants[0],
        constants[1],
        constants[2],
        constants[3],
        constants[5],
    )
    activation, l_ce, force, power = state[0], state[1], state[3], state[4]
    angles = qpos[3:9]
    _geometry(angles, terms, rest, length, arms)
    if settle:
        _settle(length, l_opt, l_slack, l_ce)
    size = history.shape[1]
    now = (head[0] + 1) % size
    head[0] = now
    # Loops, not array expressions, which would allocate a temporary each tick.
    for u in range(len(force)):
        history[0, now, u] = force[u] / f_max[u]
        history[1, now, u] = l_ce[u] / l_opt[u]
    f_ankle = history[0, (now - delays[0]) % size]
    f_knee = history[0, (now - delays[1]) % size]
    f_hip = history[0, (now - delays[2]) % size]
    l_ankle = history[1, (now - delays[0]) % size]
    l_hip = history[1, (now - delays[2]) % size]
    lean = qpos[2] - g.trunk_ref_deg * DEG
    pitch_d = qvel[2]
    for leg in range(2):
        o = 7 * leg
        knee = angles[3 * leg + 1]
        knee_d = qvel[3 + 3 * leg + 1]
        stance = stance_r if leg == 0 else stance_l
        trailing = trailing_r if leg == 0 else trailing_l
        ta_stretch = max(l_ankle[o + TA] - g.ta_loff, 0.0)
        if stance:
            load = (grf_r if leg == 0 else grf_l) / weight
            other_load = (grf_l if leg == 0 else grf_r) / weight
            stim[o + SOL] = g.pre_sol + g.g_sol * f_ankle[o + SOL]
            stim[o + TA] = g.pre_ta + g.g_ta * ta_stretch - g.g_sol_ta * f_ankle[o + SOL]
            stim[o + GAS] = g.pre_gas + g.g_gas * f_ankle[o + GAS]
            vas = g.pre_vas + g.g_vas * f_knee[o + VAS]
            # Knee near full extension and extending: the vasti are inhibited.
            if knee < g.knee_off_deg * DEG and knee_d < 0.0:
                vas -= g.knee_k * (g.knee_off_deg * DEG - knee)
            if trailing:
                vas -= g.k_bw * other_load
            stim[o + VAS] = vas
            balance = g.trunk_kp * lean + g.trunk_kd * pitch_d
            stim[o + HAM] = g.pre_ham + max(balance, 0.0) * load
            stim[o + GLU] = g.pre_glu + max(balance, 0.0) * load
            stim[o + HFL] = g.pre_hfl + max(-balance, 0.0) * load
            if trailing:
                stim[o + HFL] += g.delta_s
                stim[o + GLU] -= g.delta_s
        else:
            stim[o + SOL] = g.pre_sol
            stim[o + GAS] = g.pre_gas
            stim[o + VAS] = g.pre_vas
            stim[o + TA] = g.pre_ta + g.g_ta * ta_stretch
            stim[o + HFL] = (
                g.pre_hfl
                + g.k_lean * lean
                + g.g_hfl * max(l_hip[o + HFL] - g.hfl_loff, 0.0)
                - g.g_ham_hfl * max(l_hip[o + HAM] - g.ham_loff, 0.0)
            )
            stim[o + HAM] = g.pre_ham + g.g_ham * f_hip[o + HAM]
            stim[o + GLU] = g.pre_glu + g.g_glu * f_hip[o + HAM]
    _step_units(dt, stim, length, NEWTON_ITERATIONS, constants, state)
    for j in range(6):
        ctrl[j] = 0.0
        biasprm[j, 1] = 0.0
    heat = 0.0
    positive = 0.0
    negative = 0.0
    for u in range(len(force)):
        heat += activation[u] * mass[u]
        if power[u] > 0.0:
            positive += power[u]
        else:
            negative -= power[u]
        strain = max((length[u] - l_ce[u] - l_slack[u]) / l_slack[u], 0.0)
        k = 2.0 * f_max[u] * strain / (EPS_REF * EPS_REF * l_slack[u])
        for j in range(6):
            r = arms[u, j]
            ctrl[j] += force[u] * r
            biasprm[j, 1] -= k * r * r
    for j in range(6):
        ctrl[j] -= biasprm[j, 1] * angles[j]
    return MAINTENANCE_W_PER_KG * heat, positive, negative
