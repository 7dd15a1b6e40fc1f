"""Plants that execute the controller's joint velocity command ``qdot_c`` on the MuJoCo model.

* :class:`KinematicPlant` (the paper's assumption): the joints follow ``qdot_c`` exactly,
  ``q <- q + dt qdot_c``; MuJoCo only evaluates kinematics and contacts.
* :class:`DynamicPlant`: MuJoCo rigid-body dynamics. The commanded configuration
  ``q_cmd <- q_cmd + dt qdot_c`` is tracked by the model's position servos with velocity and
  inverse-dynamics feed-forward (:mod:`bfr_gym.envs.servo`), limited to the effort limits. By default the
  controller runs on ``q_cmd``, as on a position-controlled arm, so its guarantee holds for the commanded
  pose; the measured pose deviates from it by the servo's tracking error (``feedback="measured"`` closes
  the loop on the simulated joints instead). The drives enforce the robot's limits as a real joint
  controller does: in every physics step a joint's speed, and so its motion in that step, is clamped to its
  velocity limit, and a joint at its position limit stops there (its outward speed is removed), so the
  simulated joints never exceed either (a servo tracking a bang-bang command otherwise overshoots both).
"""

from __future__ import annotations

from typing import Final, Literal, NamedTuple, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.controller import BoundedRedundancyController
from bfr_gym.core.jit import Specialised
from bfr_gym.envs.agent_step import advance_measured
from bfr_gym.envs.dynamic_step import Drive, Physics, advance_dynamic, control_period
from bfr_gym.envs.mujoco_calls import c_functions, contact_count_index
from bfr_gym.envs.servo import InverseDynamics
from bfr_gym.errors import ConfigurationError

FloatArray = NDArray[np.float64]
PlantName = Literal["kinematic", "dynamic"]
PLANT_NAMES: tuple[PlantName, ...] = ("kinematic", "dynamic")
#: What the dynamic plant's controller works on (:class:`DynamicPlant`).
FEEDBACK_NAMES: Final = ("commanded", "measured")


class Advance(NamedTuple):
    """What happened during one agent period.

    Attributes:
        steps: Control periods executed.
        limit_joint: 1-based joint whose next command would reach its position limit (the motion stops
            before it), or None.
        bound_exceeded: A free-direction deviation left its bounds, or a non-free one its tracking tolerance,
            by more than the tolerance.
        bound_stop: The motion stopped before a step whose deviation would leave its bounds or tracking
            tolerance by more than the tolerance even without self-motion (the path needs more than the
            joint velocity limits there, or the arm is at a singularity).
        collision: The robot touches itself or the floor.
        mean_scale: Mean fraction of ``qdot_n`` kept by the controller.
        task_velocity_limited: The task part alone hit a joint velocity limit at some step.
        measured: The observation (62,) float32 and measurement vector at the new state
            (:func:`bfr_gym.envs.measurement.measure`) where the plant's compiled loop made them, else None.
    """

    steps: int
    limit_joint: int | None
    bound_exceeded: bool
    bound_stop: bool
    collision: bool
    mean_scale: float
    task_velocity_limited: bool
    measured: tuple[NDArray[np.float32], FloatArray] | None = None


def _exceeds(controller: BoundedRedundancyController, q: FloatArray, t: float, tolerance: float) -> bool:
    """A free deviation outside its bounds, or a non-free one outside its tracking tolerance, by more than
    ``tolerance`` [m, rad]."""
    deviation, lower, upper = controller.deviation(q, t)
    free = controller.region.mask
    outside = (deviation > upper + tolerance) | (deviation < lower - tolerance)
    off_track = np.abs(deviation) > controller.tracking_tolerance + tolerance
    return bool(np.any(np.where(free, outside, off_track)))


def advance_stepwise(
    plant: Plant,
    controller: BoundedRedundancyController,
    qdot_n: FloatArray,
    first_step: int,
    steps: int,
    tolerance: float,
) -> Advance:
    """The reference agent-period loop of the kinematic plant: command, apply, measure, once per control period
    (contacts are the caller's, after the period)."""
    dt = controller.dt
    exceeded = limited = bound_stop = False
    scale_sum, limit_joint, done = 0.0, None, 0
    for k in range(first_step, first_step + steps):
        command = controller.compute(plant.command_configuration(), k * dt, qdot_n)
        scale_sum += command.self_motion_scale
        limited |= command.task_velocity_limited
        if command.limit_reached:
            limit_joint = command.limit_reached[0] + 1
            break
        if command.predicted_violation > tolerance:
            bound_stop = True
            break
        plant.apply(command.joint_velocity, dt)
        done += 1
        exceeded |= _exceeds(controller, np.array(plant.data.qpos), (k + 1) * dt, tolerance)
    return Advance(done, limit_joint, exceeded, bound_stop, plant.data.ncon > 0, scale_sum / steps, limited)


#: What :meth:`Plant.save` keeps of MuJoCo's state: everything that determines the next physics step.
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _physics_state(model: mujoco.MjModel, data: mujoco.MjData) -> FloatArray:
    state = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, state, _STATE)
    return state


class Plant(Protocol):
    """Owns the simulated joint state inside ``data``."""

    data: mujoco.MjData

    def reset(self, q: FloatArray) -> None:
        """Place the robot at rest at ``q`` [rad], (7,)."""
        ...

    def command_configuration(self) -> FloatArray:
        """Configuration the controller works on [rad], (7,)."""
        ...

    def save(self) -> FloatArray:
        """Everything the plant's future depends on, as a flat array (for :meth:`load`)."""
        ...

    def load(self, state: FloatArray) -> None:
        """Return to a state from :meth:`save`, with kinematics and contacts evaluated."""
        ...

    def apply(self, joint_velocity: FloatArray, dt: float) -> None:
        """Execute ``qdot_c`` [rad/s] (7,) for ``dt`` [s]."""
        ...

    def advance(
        self, controller: BoundedRedundancyController, qdot_n: FloatArray, first_step: int, steps: int, tolerance: float
    ) -> Advance:
        """Run ``steps`` control periods from control step ``first_step`` with ``qdot_n`` [rad/s] held;
        afterwards ``data`` holds the new state with kinematics and contacts evaluated."""
        ...


class KinematicPlant:
    """Joints follow the command exactly (Euler step of the control period).

    Contacts are evaluated at the end of each agent period (25 Hz by default), not every control step:
    MuJoCo cannot be called from the compiled loop, and within 40 ms the links move a few millimetres.

    Args:
        stepwise: Run the agent period's loop from Python (:func:`advance_stepwise`, one compiled control step
            per call) instead of compiled with the measurement after it
            (:func:`bfr_gym.envs.agent_step.advance_measured`); the same results.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, stepwise: bool = False) -> None:
        self.model, self.data = model, data
        self.stepwise = stepwise
        self._advance = Specialised(advance_measured, key=5)
        # MuJoCo's array properties build a new numpy view at each access; every step reuses these.
        self._qpos, self._qvel = data.qpos, data.qvel

    def __getstate__(self) -> dict[str, object]:
        # The views would unpickle as arrays of their own, detached from the copy's data.
        return {k: v for k, v in self.__dict__.items() if k not in ("_qpos", "_qvel")}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._qpos, self._qvel = self.data.qpos, self.data.qvel

    def reset(self, q: FloatArray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        mujoco.mj_forward(self.model, self.data)

    def command_configuration(self) -> FloatArray:
        return np.array(self.data.qpos)

    def save(self) -> FloatArray:
        return _physics_state(self.model, self.data)

    def load(self, state: FloatArray) -> None:
        mujoco.mj_setState(self.model, self.data, state, _STATE)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)

    def apply(self, joint_velocity: FloatArray, dt: float) -> None:
        self.data.qpos[:] += dt * joint_velocity
        self.data.qvel[:] = joint_velocity
        self.data.time += dt

    def advance(
        self, controller: BoundedRedundancyController, qdot_n: FloatArray, first_step: int, steps: int, tolerance: float
    ) -> Advance:
        if self.stepwise:
            result = advance_stepwise(self, controller, qdot_n, first_step, steps, tolerance)
        else:
            # The kernel works on a copy of qpos (no need to make one here); its qdot_c is 0 after a stop.
            q, qdot_c, done, joint, exceeded, bound_stop, scale_sum, limited, obs, values = self._advance(
                self._qpos, first_step, qdot_n, steps, tolerance, controller.inputs_for(first_step, steps + 1)
            )
            self._qpos[:], self._qvel[:] = q, qdot_c
            self.data.time += done * controller.dt
            result = Advance(
                done, joint or None, exceeded, bound_stop, False, scale_sum / steps, limited, (obs, values)
            )
        if result.limit_joint is not None or result.bound_stop:
            self._qvel[:] = 0.0  # the motion is aborted: the arm stands still
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        return result._replace(collision=True) if self.data.ncon > 0 else result


class DynamicPlant:
    """MuJoCo dynamics with joint servos tracking the integrated command, the model's inverse dynamics fed forward.

    Per control period ``dt`` the command ``qdot_c`` moves the reference ``q_cmd`` at constant speed; in each
    physics step of the period the servo's torque is ``kp (q_ref - q) + kv (qdot_c - qdot) + tau_ff``, with
    ``q_ref`` the reference at the start of that step and ``tau_ff`` the nominal model's inverse dynamics
    (:class:`bfr_gym.envs.servo.InverseDynamics`: inertia, Coriolis, gravity, joint damping) of the commanded
    motion ``(q_cmd, qdot_c, (qdot_c - qdot_c_prev) / dt)``, all limited to the effort limits (``forcerange``).
    Gravity comes from that feed-forward, not from MuJoCo's ``gravcomp`` (set to 0 on ``model``), so it is
    the nominal model's and within the effort limits. The drives enforce the speed and position limits as
    hard constraints on every physics step (:func:`bfr_gym.envs.servo.enforce_joint_limits`). An agent period
    runs in one compiled call (:mod:`bfr_gym.envs.dynamic_step`).

    Args:
        model, data: The env's MuJoCo model and data (the plant owns the joint state in ``data``); the model needs
            the contact count of :func:`bfr_gym.envs.mujoco_calls.add_contact_count`.
        speed_limits: The joints' velocity limits [rad/s] (7,).
        feedback: ``"commanded"``: the controller works on ``q_cmd`` (its guarantee holds for the commanded
            pose; the measured one deviates by the servo's tracking error). ``"measured"``: on the simulated
            joints, as a real robot's controller reads its encoders; no pose is then guaranteed exactly, the
            measured one stays within the bounds as far as the servo tracks the command.
    """

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, speed_limits: FloatArray, feedback: str = "commanded"
    ) -> None:
        self.model, self.data = model, data
        # Position servos (MJCF <position kp kv>): gain kp, bias (0, -kp, -kv), read from the robot's file.
        kp, kv = model.actuator_gainprm[:, 0].copy(), -model.actuator_biasprm[:, 2].copy()
        if model.nu != model.nq or model.nv != model.nq or np.any(kp <= 0.0):
            raise ConfigurationError(
                f"the dynamic plant needs one <position kp=... kv=...> servo per hinge or slide joint; the model has "
                f"{model.nu} actuators for {model.nq} joints"
            )
        if feedback not in FEEDBACK_NAMES:
            raise ConfigurationError(f"unknown feedback {feedback!r}; accepted are {FEEDBACK_NAMES}")
        self.feedback = feedback
        self._contact_index = contact_count_index(model)
        self._kp, self._velocity_gain = kp, kv / kp  # the drive's nominal gains, as its command interface uses them
        model.body_gravcomp[:] = 0.0
        self._inverse_dynamics = InverseDynamics(model)
        self._links = np.unique(model.jnt_bodyid)
        self._nominal = (
            model.body_mass[self._links].copy(),
            model.body_inertia[self._links].copy(),
            model.actuator_gainprm[:, 0].copy(),
            model.actuator_biasprm[:, 1:3].copy(),
        )
        self._q_cmd = np.zeros(model.nq)
        self._qdot_c = np.zeros(model.nq)  # the previous command, for the commanded acceleration
        self._lower, self._upper = model.jnt_range[:, 0].copy(), model.jnt_range[:, 1].copy()
        self._speed_limits = speed_limits
        self._advance = Specialised(advance_dynamic, key=10)
        self._bind()

    def _bind(self) -> None:
        """The compiled period's views of the MuJoCo data and its functions on their addresses (numpy views and
        addresses belong to this process: rebuilt after unpickling)."""
        data, inverse = self.data, self._inverse_dynamics
        self._drive = Drive(
            data.qpos, data.qvel, data.ctrl, data.sensordata, inverse.data.qpos, inverse.data.qvel,
            inverse.data.qacc, inverse.data.qfrc_inverse, self._q_cmd, self._qdot_c, self._kp, self._velocity_gain,
            self._speed_limits, self._lower, self._upper, np.empty(self.model.nq),
        )  # fmt: skip
        self._physics = Physics(
            *c_functions(), self.model._address, data._address, inverse.model._address, inverse.data._address
        )

    def __getstate__(self) -> dict[str, object]:
        return {k: v for k, v in self.__dict__.items() if k not in ("_drive", "_physics")}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._bind()

    def perturb(self, mass_scale: FloatArray, servo_gain_scale: FloatArray) -> None:
        """Scale the simulated links' masses and inertias (one factor per link with a joint) and the servos'
        torque per command (one per joint) against the nominal model; the feed-forward keeps the nominal one.
        Before :meth:`reset` (it recomputes MuJoCo's derived constants on ``data``)."""
        mass, inertia, gain, bias = self._nominal
        self.model.body_mass[self._links] = mass * mass_scale
        self.model.body_inertia[self._links] = inertia * mass_scale[:, None]
        self.model.actuator_gainprm[:, 0] = gain * servo_gain_scale
        self.model.actuator_biasprm[:, 1:3] = bias * servo_gain_scale[:, None]
        mujoco.mj_setConst(self.model, self.data)

    @property
    def links(self) -> int:
        """Number of links :meth:`perturb` scales."""
        return int(self._links.size)

    def reset(self, q: FloatArray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        self.data.ctrl[:] = q
        self._q_cmd[:] = q  # in place: the compiled period's views hold these arrays
        self._qdot_c[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def command_configuration(self) -> FloatArray:
        return self._q_cmd.copy() if self.feedback == "commanded" else np.array(self.data.qpos)

    def save(self) -> FloatArray:
        return np.concatenate([_physics_state(self.model, self.data), self._q_cmd, self._qdot_c])

    def load(self, state: FloatArray) -> None:
        nq = self.model.nq
        mujoco.mj_setState(self.model, self.data, state[: -2 * nq], _STATE)
        self._q_cmd[:], self._qdot_c[:] = state[-2 * nq : -nq], state[-nq:]
        mujoco.mj_forward(self.model, self.data)

    def apply(self, joint_velocity: FloatArray, dt: float) -> None:
        control_period(
            self._physics, self._drive, np.asarray(joint_velocity, dtype=float), dt, self.model.opt.timestep,
            self._substeps(dt),
        )  # fmt: skip

    def _substeps(self, dt: float) -> int:
        """Physics steps per control period ``dt`` [s]."""
        h = float(self.model.opt.timestep)
        substeps = round(dt / h)
        if substeps < 1 or abs(substeps * h - dt) > 1e-12:
            raise ConfigurationError(f"control period {dt} s must be a multiple of the simulation step {h} s")
        return substeps

    def advance(
        self, controller: BoundedRedundancyController, qdot_n: FloatArray, first_step: int, steps: int, tolerance: float
    ) -> Advance:
        # The kinematic plant's compiled control step on the configuration the controller works on, then the
        # physics; cost and contacts from the simulated joints after every control step.
        done, joint, exceeded, bound_stop, collision, scale_sum, limited = self._advance(
            self._physics, self._drive, self._contact_index, self.model.opt.timestep, self._substeps(controller.dt),
            self.feedback == "measured", first_step, qdot_n, steps, tolerance,
            controller.inputs_for(first_step, steps + 1),
        )  # fmt: skip
        return Advance(done, joint or None, exceeded, bound_stop, collision, scale_sum / steps, limited)


def make_plant(
    name: str,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    speed_limits: FloatArray,
    implementation: str = "auto",
    feedback: str = "commanded",
) -> Plant:
    """The plant called ``name`` (``"kinematic"`` or ``"dynamic"``); ``speed_limits`` [rad/s] (7,) are the
    joints' velocity limits (the kinematic plant's commands respect them already). ``implementation``
    ``"reference"`` runs the kinematic plant's loop stepwise from Python (``"auto"``: compiled); ``feedback``
    is the dynamic plant's (:class:`DynamicPlant`)."""
    if name == "kinematic":
        return KinematicPlant(model, data, stepwise=implementation == "reference")
    if name == "dynamic":
        return DynamicPlant(model, data, speed_limits, feedback)
    raise ConfigurationError(f"unknown plant {name!r}; accepted are {PLANT_NAMES}")
