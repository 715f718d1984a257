"""Perturbations: the simulated world made to differ from the arm's nominal model.

A `Perturbation` changes what is simulated, never what a controller believes: the classical
controllers build their own `Arm` from the MJCF file (`baselines.classical.common`), and the RL
agents know only what they were trained on. Each field is one axis of the robustness study
(`baselines.robustness`); the defaults are the nominal world.

- payload: `payload_mass` kg at `payload_com` (m, in the flange frame: z along the tool axis),
  a solid sphere of radius `PAYLOAD_RADIUS` fixed to the flange;
- link masses and centres of mass: `link_mass_scale` (the simulated mass and rotational inertia
  of each link over the nominal), `link_com_scale` (each link's centre of mass, in its own frame,
  scaled about the link's origin);
- joint friction: `joint_frictionloss` (Coulomb, N m, MuJoCo's dof frictionloss; the nominal arm
  has none) and `joint_damping_scale` (viscous, over the nominal 0.5 N m s/rad);
- `torque_gain`: each drive's torque over the torque it was asked for (its command and its
  servo terms, not the drive's own gravity compensation; the torque limits still bound what the
  joint receives);
- delay: `action_delay` env steps plus `substep_latency` physics substeps between an action and
  the drives acting on it (MuJoCo's actuator delay). Until the first action arrives the drives
  act on the controls that held the arm at rest before the episode: the servo target q0 in the
  position modes, the nominal model's gravity torque at q0 in `torque` mode, nothing on top of
  the drive's compensation in `torque_gravcomp`. A drive's own servo loop is not delayed;
- observation noise: Gaussian noise of standard deviation `q_noise_std` (rad) and
  `dq_noise_std` (rad/s) on the measured q and dq in the observation; the end-effector position
  in the observation is then the forward kinematics of the noisy q, and its velocity the
  difference of consecutive noisy positions over the control period, as a controller reading
  encoders would estimate them. The task scores the true state;
- contact (ArmImpedance-v0): `surface_stiffness_scale` (the contact's reference stiffness over
  the task's: MuJoCo's solref time constant divided by its square root; the force per depth
  follows it monotonically but not in proportion, since solimp's impedance, a function of the
  depth, takes part: x1.6 at scale 4, x0.31 at 0.25 under the impedance controller's press,
  tests/test_perturbations.py), `surface_friction_scale` and
  `surface_offset` (m, the surface moved along its normal towards the arm: positive presses
  earlier, negative leaves the reference short of it). The task's reference and its scoring keep
  the nominal surface: where the controller believes the surface to be.

The drives' gravity compensation (the torque_gravcomp and servo control modes: MuJoCo's gravcomp
through the actuators) is the drive's own model of the arm: it holds the nominal link masses
(each body's gravcomp is set to nominal over simulated mass) and no payload. MuJoCo applies it at
each link's simulated centre of mass, so under `link_com_scale` the drive's compensation knows
the true centre of mass: the one part of the nominal model the servo modes get for free.

Per episode: `ArmEnv(perturbation=...)` is the default of every episode, `randomize={field:
(low, high)}` samples the listed fields per episode (uniform; integers for the delays; per joint
or per link for the per-joint fields, per axis for `payload_com`), and
`reset(options={"perturbation": {...}})` sets one episode's outright. Sampling draws from a
generator of its own, seeded from the reset's seed, so the task's episode (targets, references)
is the same as in the nominal world for the same seed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, cast

import mujoco
import numpy as np

from arm_envs import checks

#: The payload's radius (m): a solid sphere, I = 2/5 m r^2 about each axis.
PAYLOAD_RADIUS = 0.05
#: The payload body added under the flange.
PAYLOAD_BODY = "payload"
#: The bounds of each field (inclusive): wide enough for any study, narrow enough to refuse a
#: typo (a payload of 100 kg, a torque gain of 0).
BOUNDS: dict[str, tuple[float, float]] = {
    "payload_mass": (0.0, 20.0),
    "payload_com": (-0.3, 0.3),
    "link_mass_scale": (0.1, 10.0),
    "link_com_scale": (0.0, 5.0),
    "joint_frictionloss": (0.0, 50.0),
    "joint_damping_scale": (0.0, 100.0),
    "torque_gain": (0.1, 3.0),
    "action_delay": (0, 25),
    "substep_latency": (0, 10_000),
    "q_noise_std": (0.0, 0.5),
    "dq_noise_std": (0.0, 5.0),
    "surface_stiffness_scale": (0.01, 100.0),
    "surface_friction_scale": (0.0, 20.0),
    "surface_offset": (-0.1, 0.1),
}
#: Fields that hold one value per joint (a number sets every joint) and per link.
PER_JOINT = (
    "link_mass_scale",
    "link_com_scale",
    "joint_frictionloss",
    "joint_damping_scale",
    "torque_gain",
    "q_noise_std",
    "dq_noise_std",
)
INTEGER_FIELDS = ("action_delay", "substep_latency")
#: The fields that need the impedance task's surface.
SURFACE_FIELDS = ("surface_stiffness_scale", "surface_friction_scale", "surface_offset")


@dataclass(frozen=True, eq=False)
class Perturbation:
    """One episode's world (see the module's docs). Per-joint fields are float64 arrays of one
    value per arm joint after `checked`; a number means every joint."""

    payload_mass: float = 0.0
    payload_com: Any = (0.0, 0.0, 0.0)
    link_mass_scale: Any = 1.0
    link_com_scale: Any = 1.0
    joint_frictionloss: Any = 0.0
    joint_damping_scale: Any = 1.0
    torque_gain: Any = 1.0
    action_delay: int = 0
    substep_latency: int = 0
    q_noise_std: Any = 0.0
    dq_noise_std: Any = 0.0
    surface_stiffness_scale: float = 1.0
    surface_friction_scale: float = 1.0
    surface_offset: float = 0.0

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Perturbation):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, name), getattr(other, name)) for name in FIELD_NAMES
        )

    __hash__ = None  # type: ignore[assignment]  # (arrays inside: not hashable)

    def changes(self) -> dict[str, Any]:
        """The fields that differ from the nominal world, as plain Python values."""
        nominal = NOMINAL_VALUES
        changed = {}
        for name in FIELD_NAMES:
            value = getattr(self, name)
            if not np.all(np.asarray(value) == nominal[name]):
                changed[name] = value.tolist() if isinstance(value, np.ndarray) else value
        return changed

    @property
    def is_nominal(self) -> bool:
        """Whether this is the nominal world (a massless payload's position changes nothing)."""
        changed = self.changes()
        if self.payload_mass == 0.0:
            changed.pop("payload_com", None)
        return not changed

    def delay_substeps(self, frame_skip: int) -> int:
        """The delay between an action and the drives acting on it, in physics substeps."""
        return int(self.action_delay) * int(frame_skip) + int(self.substep_latency)


FIELD_NAMES = tuple(f.name for f in dataclasses.fields(Perturbation))
NOMINAL_VALUES: dict[str, Any] = {
    f.name: np.asarray(f.default) for f in dataclasses.fields(Perturbation)
}


def checked(value: Perturbation | Mapping[str, Any] | None, name: str, joints: int) -> Perturbation:
    """`value` (a Perturbation, a mapping of its fields, or None: nominal) as a Perturbation
    with every field checked (the bounds in `BOUNDS`) and per-joint fields as (joints,)
    float64 arrays, or a clear error naming `name` and the field."""
    if value is None:
        value = {}
    if isinstance(value, Perturbation):
        value = {key: getattr(value, key) for key in FIELD_NAMES}
    if not isinstance(value, Mapping):
        raise TypeError(
            f"{name} must be a dict of perturbation fields (or None), got {type(value).__name__}"
        )
    checks.option_keys(
        dict(value), FIELD_NAMES, name=name, unknown_label=f"{name} field(s)", context=""
    )
    fields: dict[str, Any] = {}
    for key, given in value.items():
        label = f"{name}[{key!r}]"
        low, high = BOUNDS[key]
        if key in INTEGER_FIELDS:
            fields[key] = checks.integer(label, given, low=int(low), high=int(high))
        elif key == "payload_com":
            com = checks.real_array(label, given, (3,), expected="a position (x, y, z) in m")
            if np.any(np.abs(com) > high):
                raise ValueError(f"{label} must lie within +-{high} m per axis, got {com.tolist()}")
            fields[key] = com.copy()
        elif key in PER_JOINT:
            array = checks.real_array(
                label, given, ndim=(0, 1), expected="a number or one per joint"
            )
            if array.ndim == 1 and array.shape != (joints,):
                raise ValueError(
                    f"{label} must be a number or {joints} numbers (one per joint), "
                    f"got shape {array.shape}"
                )
            if np.any(array < low) or np.any(array > high):
                raise ValueError(
                    f"{label} must lie in [{low}, {high}], got {checks.describe(array.tolist())}"
                )
            fields[key] = np.broadcast_to(array, (joints,)).astype(np.float64)
        else:
            fields[key] = checks.real_number(label, given, low=low, high=high)
    for key in PER_JOINT:
        fields.setdefault(key, np.full(joints, float(NOMINAL_VALUES[key])))
    fields.setdefault("payload_com", np.zeros(3))
    return Perturbation(**fields)


@dataclass(frozen=True)
class Randomization:
    """Ranges to sample per episode: field -> (low, high), within `BOUNDS`."""

    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)

    def sample(self, rng: np.random.Generator, base: Perturbation, joints: int) -> Perturbation:
        """`base` with each listed field drawn uniformly from its range (integers inclusive;
        per joint for per-joint fields, per axis for payload_com)."""
        drawn: dict[str, Any] = {key: getattr(base, key) for key in FIELD_NAMES}
        for key, (low, high) in self.ranges.items():
            if key in INTEGER_FIELDS:
                drawn[key] = int(rng.integers(int(low), int(high) + 1))
            elif key == "payload_com":
                drawn[key] = rng.uniform(low, high, size=3)
            elif key in PER_JOINT:
                drawn[key] = rng.uniform(low, high, size=joints)
            else:
                drawn[key] = float(rng.uniform(low, high))
        return Perturbation(**drawn)

    def largest(self, key: str) -> float:
        """The largest value the ranges allow for `key` (0 where it is not randomised)."""
        return float(self.ranges[key][1]) if key in self.ranges else 0.0


def checked_randomization(
    value: Mapping[str, Any] | None, name: str = "randomize"
) -> Randomization:
    """`value` ({field: (low, high)} or None) as a `Randomization`, or a clear error."""
    if value is None:
        return Randomization()
    if not isinstance(value, Mapping):
        raise TypeError(
            f"{name} must be a dict {{field: (low, high)}} (or None), got {type(value).__name__}"
        )
    checks.option_keys(dict(value), FIELD_NAMES, name=name, unknown_label=f"{name} field(s)")
    ranges: dict[str, tuple[float, float]] = {}
    for key, given in value.items():
        label = f"{name}[{key!r}]"
        bounds = checks.real_array(label, given, (2,), expected="a range (low, high)", restate=True)
        low, high = (float(bound) for bound in bounds)
        lowest, highest = BOUNDS[key]
        if not lowest <= low <= high <= highest:
            raise ValueError(
                f"{label} must be (low, high) with {lowest} <= low <= high <= {highest}, "
                f"got {bounds.tolist()}"
            )
        if key in INTEGER_FIELDS and not (low.is_integer() and high.is_integer()):
            raise ValueError(f"{label} must be a range of integers, got {bounds.tolist()}")
        ranges[key] = (low, high)
    return Randomization(ranges)


def add_payload_body(spec: mujoco.MjSpec, flange_body: str, flange_offset: np.ndarray) -> None:
    """Add the (massless until perturbed) payload body under the flange, with no gravity
    compensation: a drive does not know what it carries. Massless, it changes no number of the
    nominal simulation."""
    body = spec.body(flange_body).add_body(name=PAYLOAD_BODY, pos=list(flange_offset))
    body.explicitinertial = True
    body.mass = 0.0
    body.inertia = [0.0, 0.0, 0.0]
    body.ipos = [0.0, 0.0, 0.0]  # (MjSpec's default is unset: NaN)
    body.gravcomp = 0.0


class PerturbedWorld:
    """Applies `Perturbation`s to one env's compiled model, always from the nominal values
    (copied once, at construction), so an episode's perturbation never accumulates on the
    previous one's."""

    def __init__(
        self,
        model: mujoco.MjModel,
        arm_bodies: np.ndarray,
        dof_ids: np.ndarray,
        surface_geom: int,
        surface_normal: np.ndarray | None,
        delay_capacity: int,
    ) -> None:
        self.model = model
        self.arm_bodies = np.asarray(arm_bodies, dtype=np.intp)
        self.dofs = np.asarray(dof_ids, dtype=np.intp)
        self.payload = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY)
        self.surface_geom = int(surface_geom)
        self.surface_normal = None if surface_normal is None else np.array(surface_normal)
        #: The largest delay (physics substeps) the actuators' history buffers hold.
        self.delay_capacity = int(delay_capacity)
        self._nominal = {
            name: np.array(getattr(model, name))
            for name in (
                "body_mass",
                "body_inertia",
                "body_ipos",
                "body_gravcomp",
                "dof_frictionloss",
                "dof_damping",
                "actuator_gainprm",
                "actuator_biasprm",
                "actuator_delay",
                "body_pos",
                "geom_solref",
                "geom_friction",
            )
        }
        #: Whether the model's mass distribution differs from the nominal one (its derived
        #: constants then follow it: `_set_constants`).
        self._masses_changed = False
        self._scratch: mujoco.MjData | None = None

    def apply(self, perturbation: Perturbation, frame_skip: int) -> None:
        """Set the model to the nominal world changed by `perturbation` (it acts from the next
        physics step on)."""
        model, nominal = self.model, self._nominal
        for name, values in nominal.items():
            getattr(model, name)[...] = values
        bodies = self.arm_bodies
        mass_scale = perturbation.link_mass_scale
        model.body_mass[bodies] = nominal["body_mass"][bodies] * mass_scale
        model.body_inertia[bodies] = nominal["body_inertia"][bodies] * mass_scale[:, None]
        model.body_ipos[bodies] = (
            nominal["body_ipos"][bodies] * perturbation.link_com_scale[:, None]
        )
        compensated = nominal["body_gravcomp"][bodies] > 0.0
        # the drive's compensation holds the nominal masses (see the module's docs)
        model.body_gravcomp[bodies] = np.where(
            compensated, nominal["body_gravcomp"][bodies] / mass_scale, 0.0
        )
        if self.payload >= 0:
            mass = float(perturbation.payload_mass)
            model.body_mass[self.payload] = mass
            model.body_inertia[self.payload] = 0.4 * mass * PAYLOAD_RADIUS**2
            model.body_ipos[self.payload] = perturbation.payload_com
        dofs = self.dofs
        model.dof_frictionloss[dofs] = nominal["dof_frictionloss"][dofs] + (
            perturbation.joint_frictionloss
        )
        model.dof_damping[dofs] = nominal["dof_damping"][dofs] * perturbation.joint_damping_scale
        gain = perturbation.torque_gain
        model.actuator_gainprm[:, 0] = nominal["actuator_gainprm"][:, 0] * gain
        model.actuator_biasprm[:, :3] = nominal["actuator_biasprm"][:, :3] * gain[:, None]
        delay = perturbation.delay_substeps(frame_skip)
        if delay > self.delay_capacity:
            raise ValueError(
                f"perturbation: a delay of {perturbation.action_delay} steps + "
                f"{perturbation.substep_latency} substeps ({delay} substeps) exceeds this env's "
                f"delay buffer ({self.delay_capacity} substeps); make the env with a "
                "`perturbation` or `randomize` delay at least this large"
            )
        # MuJoCo reads the delayed control from its history at time t - delay, zero-order hold:
        # half a step short of d steps, so that the clock's rounding (t is a sum of timesteps)
        # never tips the lookup onto the sample before (exactly d substeps back, at any t)
        model.actuator_delay[:] = (delay - 0.5) * model.opt.timestep if delay else 0.0
        masses_changed = not (
            np.array_equal(model.body_mass, nominal["body_mass"])
            and np.array_equal(model.body_ipos, nominal["body_ipos"])
            and np.array_equal(model.body_inertia, nominal["body_inertia"])
        )
        if masses_changed or self._masses_changed:
            self._set_constants()
        self._masses_changed = masses_changed
        surface = SURFACE_FIELDS
        changed = {key for key in surface if getattr(perturbation, key) != NOMINAL_VALUES[key]}
        if changed and self.surface_geom < 0:
            raise ValueError(
                f"perturbation fields {sorted(changed)} act on the impedance task's surface; "
                "this env has none"
            )
        if self.surface_geom >= 0:
            geom = self.surface_geom
            model.geom_solref[geom, 0] = nominal["geom_solref"][geom, 0] / math.sqrt(
                perturbation.surface_stiffness_scale
            )
            model.geom_friction[geom, 0] = (
                nominal["geom_friction"][geom, 0] * perturbation.surface_friction_scale
            )
            normal = self.surface_normal if self.surface_normal is not None else np.zeros(3)
            # (the normal points from the free side into the surface: towards the arm is -normal)
            # The surface's body moves, not the geom within it: MuJoCo culls a body's geoms by
            # bounds computed once in the body's frame.
            body = int(model.geom_bodyid[geom])
            model.body_pos[body] = nominal["body_pos"][body] - perturbation.surface_offset * normal

    def _set_constants(self) -> None:
        """Recompute what MuJoCo derives from the masses when it compiles (subtree masses, the
        inverse weights that scale the constraints' softness, ...): `mj_setConst`, as after any
        change of a model's inertial fields."""
        if self._scratch is None:
            self._scratch = mujoco.MjData(self.model)
        mujoco.mj_setConst(self.model, self._scratch)

    def hold_delayed_controls(self, data: mujoco.MjData, controls: np.ndarray) -> None:
        """Fill the actuators' history with `controls`, which the drives then act on until the
        first delayed action arrives (the episode's start: no command is older)."""
        model = self.model
        if model.nhistory == 0:
            return
        for actuator in range(model.nu):
            samples = int(model.actuator_history[actuator, 0])
            if samples:
                values = np.full((samples, 1), float(controls[actuator]))
                mujoco.mj_initCtrlHistory(model, data, actuator, None, values)


class MeasurementNoise:
    """The observation's q and dq with Gaussian noise, and the end-effector position and velocity
    estimated from the noisy q (see the module's docs). One per env; `reset` starts an episode."""

    def __init__(self, arm: Any, dt: float, layout: Mapping[str, slice], goal: bool) -> None:
        self.arm = arm
        self.dt = float(dt)
        self.layout = dict(layout)
        self.goal = bool(goal)  # a goal-conditioned Dict observation (achieved_goal too)
        self.q_std = np.zeros(arm.n)
        self.dq_std = np.zeros(arm.n)
        self.rng = np.random.default_rng(0)
        self.previous_ee = np.zeros(3)
        self.active = False

    def reset(self, perturbation: Perturbation, rng: np.random.Generator) -> None:
        self.q_std = np.array(perturbation.q_noise_std, dtype=np.float64)
        self.dq_std = np.array(perturbation.dq_noise_std, dtype=np.float64)
        self.active = bool(np.any(self.q_std > 0) or np.any(self.dq_std > 0))
        self.rng = rng
        self.previous_ee = np.zeros(3)

    def corrupt(self, observation: Any, first: bool) -> Any:
        """The observation (one arm's: an array or a dict of arrays) as the noisy sensors give
        it, written in place; `first`: the episode's first observation (its ee velocity 0)."""
        if not self.active:
            return observation
        vector = observation["observation"] if self.goal else observation
        layout = self.layout
        q = vector[layout["q"]] + self.q_std * self.rng.standard_normal(self.q_std.size)
        dq = vector[layout["dq"]] + self.dq_std * self.rng.standard_normal(self.dq_std.size)
        ee = self.arm.fk(q)[0]
        velocity = np.zeros(3) if first else (ee - self.previous_ee) / self.dt
        self.previous_ee = ee.copy()
        vector[layout["q"]] = q
        vector[layout["dq"]] = dq
        vector[layout["ee_pos"]] = ee
        vector[layout["ee_vel"]] = velocity
        if self.goal:
            observation["achieved_goal"][...] = ee
        return observation


def perturbation_rngs(
    seed_source: np.random.Generator,
) -> tuple[np.random.Generator, np.random.Generator]:
    """Two generators, for the randomised draws and for the observation noise, independent of
    the task's draws and of each other (so an episode's draw does not depend on how many steps
    the previous episode had): children of the env's seed sequence (spawning leaves the env's
    own stream untouched)."""
    seed_seq = cast(np.random.SeedSequence, seed_source.bit_generator.seed_seq)
    draws, noise = seed_seq.spawn(2)
    return np.random.Generator(np.random.PCG64(draws)), np.random.Generator(np.random.PCG64(noise))
