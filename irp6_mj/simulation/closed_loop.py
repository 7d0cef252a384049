"""The closed loop: MuJoCo steps the plant, the controller runs every Ts (zero-order hold).

The model's ``opt.timestep`` (``models/irp6.xml``: 5 ms, RK4) is the largest physics
step; each control period Ts is split into ``ceil(Ts / timestep)`` equal sub-steps (the
loop steps its own copy of the plant model with ``opt.timestep`` set to that sub-step). The choice is checked by the
convergence test ``tests/test_closed_loop.py::test_physics_timestep_converged``. The
controller's command is written to ``data.ctrl``; the actuators clamp it to eq. 5 (the
arm's torque limits), and a request beyond the limit is logged as saturation. An arm with
a torque-rate limit (``limits.torque_rate_limit``) has its torque's change per step
bounded as well (:mod:`~irp6_mj.simulation.rate_limit`), for every controller. All sub-steps of one control period
advance in a single ``mj_step(..., nstep)`` call.

The run stops as diverged (:attr:`ClosedLoop.status`, :attr:`ClosedLoop.diverged_reason`)
on a non-finite command from the controller or the actuator model (checked before MuJoCo
sees it), on MuJoCo's warnings that it changed the plant on its own during a step (bad
accelerations, positions, velocities or controls: it resets the plant or zeroes the
actuators), and on a state beyond ``MAX_ABS_Q`` / ``MAX_ABS_QD``.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable

import mujoco
import numpy as np

from irp6_mj.control.base import Controller
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.errors import ParameterError, StateError
from irp6_mj.model.limits import ArmLimits
from irp6_mj.simulation.rate_limit import TorqueRateLimiter, rate_limited
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.simulation.trajectory import JointTrajectory
from irp6_mj.validation import check_vector

MAX_ABS_Q = 50.0
"""|q| [rad] beyond which a run counts as diverged."""
MAX_ABS_QD = 100.0
"""|qd| [rad/s] beyond which a run counts as diverged."""

_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_REMEDY_STATE = "the law drove the state beyond what MuJoCo integrates: lower its gains or its torques"
_MJ_WARNINGS = (
    (int(mujoco.mjtWarning.mjWARN_BADQPOS), "mjWARN_BADQPOS", "a non-finite or huge (> 1e10) joint position",
     "reset the plant to its home pose", _REMEDY_STATE),
    (int(mujoco.mjtWarning.mjWARN_BADQVEL), "mjWARN_BADQVEL", "a non-finite or huge (> 1e10) joint velocity",
     "reset the plant to its home pose", _REMEDY_STATE),
    (int(mujoco.mjtWarning.mjWARN_BADCTRL), "mjWARN_BADCTRL", "a non-finite or huge (> 1e10) actuator command",
     "zeroed every actuator", "keep the commands within 1e10 N m or limit the actuators (ctrllimited)"),
)  # fmt: skip
"""MuJoCo's warnings on which it quietly changes the plant during a step, as (index, name,
what it found, what it did, what to do); each ends the run as diverged. mjWARN_BADQACC has
its own check in the loop."""

SensorModel = Callable[[int, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(k, q, qd) -> measured (q, qd): noise or faults on the controller's measurements."""
Disturbance = Callable[[float], np.ndarray]
"""t -> external joint torque [N m] (n,) added to the plant as ``qfrc_applied``."""
ActuatorModel = Callable[[int, np.ndarray], np.ndarray]
"""(k, commanded torque [N m]) -> torque [N m] written to the actuators (lag, noise); the
log keeps the controller's command as ``tau_cmd`` and the applied torque as ``tau``."""


class ClosedLoop:
    """Steppable simulation of one controller on one trajectory.

    Args:
        model: compiled torque-driven model (the plant: the IRp-6's or any arm's).
        controller: the controller (its dynamics may come from another model).
        trajectory: the desired move.
        duration: simulated time [s].
        q0, qd0: initial state; default the trajectory's start, at rest.
        sensor: optional measurement model (noise, faults).
        disturbance: optional external torque on the plant.
        actuator: optional actuator model between the controller and the plant.
        limits: the plant's joints (default the controller's ``dynamics.limits``); a
            finite ``torque_rate_limit`` bounds the applied torque's change per step.

    Raises:
        ParameterError: if ``duration`` is not a positive number.
        StateError: if ``q0`` or ``qd0`` is not a finite vector of the model's nv entries, or
            has an entry beyond MuJoCo's 1e10 (MuJoCo would reset such a start to the home pose).
    """

    def __init__(self, model: mujoco.MjModel, controller: Controller, trajectory: JointTrajectory, duration: float,
                 q0: np.ndarray | None = None, qd0: np.ndarray | None = None, sensor: SensorModel | None = None,
                 disturbance: Disturbance | None = None, actuator: ActuatorModel | None = None,
                 limits: ArmLimits | None = None) -> None:  # fmt: skip
        if not (np.isfinite(duration) and duration > 0):
            raise ParameterError(f"duration must be a positive number of seconds, got {duration!r}")
        self.Ts = controller.Ts
        self.n_sub = max(1, int(np.ceil(self.Ts / model.opt.timestep - 1e-9)))
        self.model = copy.copy(model)  # the caller's model keeps its timestep
        self.model.opt.timestep = self.Ts / self.n_sub
        self.data = mujoco.MjData(self.model)
        self.controller = controller
        self.trajectory = trajectory
        self.n_steps = int(round(duration / self.Ts))
        self.duration = self.n_steps * self.Ts
        self.q0 = trajectory.q_start.copy() if q0 is None else np.asarray(q0, float).copy()
        self.qd0 = np.zeros(model.nv) if qd0 is None else np.asarray(qd0, float).copy()
        self.sensor = sensor
        self.disturbance = disturbance
        self.actuator = actuator
        self.limits = controller.dynamics.limits if limits is None else limits.validated()
        if self.limits.n != model.nv:
            raise ParameterError(f"limits name {self.limits.n} joints; the plant has nv = {model.nv}")
        self._rate: TorqueRateLimiter | None = None
        # MuJoCo would reset a non-finite start to the model's home pose without a word.
        check_vector(self.q0, "q0", model.nv)
        check_vector(self.qd0, "qd0", model.nv)
        # ... and a finite one beyond its mjMAXVAL = 1e10 as well.
        _check_within_mujoco(self.q0, "q0")
        _check_within_mujoco(self.qd0, "qd0")
        self._mj_warnings = tuple(self.data.warning[i] for i, *_ in _MJ_WARNINGS)
        self.reset()

    # ------------------------------------------------------------------ stepping
    def _sample_reference(self, horizon: int) -> TrajectoryPoint:
        t = self.Ts * np.arange(self.n_steps + horizon + 1)
        return self.trajectory(t)

    def reset(self) -> None:
        """Put the plant back at the initial state and restart the controller."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.q0
        self.data.qvel[:] = self.qd0
        mujoco.mj_forward(self.model, self.data)
        if rate_limited(self.limits):  # before the first step the plant held the start pose
            tau0 = self.controller.dynamics.gravity(self.q0)
            self._rate = TorqueRateLimiter(self.limits, self.Ts, tau0)
        self.k = 0
        self.status = "ok"
        self.diverged_reason = ""
        n, K = self.model.nv, self.n_steps
        self._buf = {
            "q": np.zeros((K, n)), "qd": np.zeros((K, n)), "tau_cmd": np.zeros((K, n)),
            "tau": np.zeros((K, n)), "compute_time": np.zeros(K), "qp_iterations": np.zeros(K, dtype=np.int64),
        }  # fmt: skip
        self.attach(self.controller, u_prev=None)

    def attach(self, controller: Controller, u_prev: np.ndarray | None = None) -> None:
        """Hand the loop to ``controller`` from the current step on (a controller swap)."""
        if controller.Ts != self.Ts:
            raise ParameterError(f"controller Ts = {controller.Ts} s differs from the loop's {self.Ts} s")
        self.controller = controller
        self.ref = self._sample_reference(controller.horizon)
        ref_k = TrajectoryPoint(*(a[self.k :] for a in self.ref))
        controller.reset(ref_k, self.data.qpos.copy(), self.data.qvel.copy(), u_prev)
        self._k_offset = self.k

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps or self.status != "ok"

    @property
    def time(self) -> float:
        return self.k * self.Ts

    def step(self, n: int = 1) -> None:
        """Advance ``n`` control periods (stops early at the end or on divergence).

        A law that diverges overflows on its way: the loop reports that as divergence
        (:attr:`status`, :attr:`diverged_reason`), so numpy's floating-point warnings are
        silenced while it steps.
        """
        with np.errstate(all="ignore"):
            self._advance(n)

    def _advance(self, n: int) -> None:
        # The hot path: the views of the data and the log rows are fetched once per call;
        # a step allocates nothing beyond what the controller and the sensor return. The
        # finiteness and range checks first try one Euclidean norm per vector (a finite
        # norm within the limit implies every entry is finite and within it) and fall back
        # to the entry-wise tests, which give the reason, only when that fails.
        m, d, buf = self.model, self.data, self._buf
        qpos, qvel, ctrl, force = d.qpos, d.qvel, d.ctrl, d.actuator_force
        badqacc = d.warning[_BADQACC]
        mj_warned = self._mj_warnings
        qpos_w, qvel_w, ctrl_w = mj_warned
        bq, bqd, btc, bt = buf["q"], buf["qd"], buf["tau_cmd"], buf["tau"]
        bct, bit = buf["compute_time"], buf["qp_iterations"]
        sensor, disturbance, n_sub, Ts = self.sensor, self.disturbance, self.n_sub, self.Ts
        actuator, rate = self.actuator, self._rate
        if rate is not None:  # the plant's rate limit after any actuator model
            actuator = rate if actuator is None else (lambda k, tau, a=actuator: rate(k, a(k, tau)))
        clock, norm, isfinite, mj_step = time.perf_counter, mujoco.mju_norm, math.isfinite, mujoco.mj_step
        for _ in range(n):
            k = self.k
            if k >= self.n_steps or self.status != "ok":
                return
            # Rows k of the log hold the state at the start of the period; they are fresh
            # arrays no later step writes to, handed to the sensor / controller as copies were.
            q, qd = bq[k], bqd[k]
            q[:] = qpos
            qd[:] = qvel
            q_meas, qd_meas = (q, qd) if sensor is None else sensor(k, q, qd)
            controller = self.controller
            it0 = len(controller.stats.qp_iterations)
            t0 = clock()
            tau_cmd = controller.compute(k - self._k_offset, q_meas, qd_meas)
            elapsed = clock() - t0
            try:
                finite = isfinite(norm(tau_cmd))
            except TypeError:  # not a vector mju_norm takes: decide entry-wise
                finite = False
            if not finite and not np.all(np.isfinite(tau_cmd)):
                self._diverge(f"controller returned a non-finite torque at t = {k * Ts:.3f} s")
                return
            ctrl[:] = tau_cmd if actuator is None else actuator(k, tau_cmd)
            if actuator is not None and not (isfinite(norm(ctrl)) or np.all(np.isfinite(ctrl))):
                # Diverge before MuJoCo sees it: it would zero every actuator on NaN and clamp
                # inf to the torque limit, and the run would report ok.
                self._diverge(
                    f"actuator model returned a non-finite torque at t = {k * Ts:.3f} s (step {k}); "
                    "the plant was not stepped with it: make the actuator model return finite torques"
                )
                return
            if disturbance is not None:
                d.qfrc_applied[:] = disturbance(k * Ts)
            mj_step(m, d, n_sub)
            its = controller.stats.qp_iterations
            btc[k] = tau_cmd
            bt[k] = force
            bct[k] = elapsed
            bit[k] = its[-1] if len(its) > it0 else 0
            self.k = k = k + 1
            if (qpos_w.number or qvel_w.number or ctrl_w.number) and not badqacc.number:
                # MuJoCo reset the plant or zeroed the actuators (non-finite accelerations
                # too are reported by the checks below).
                _, name, found, did, remedy = _MJ_WARNINGS[next(i for i, w in enumerate(mj_warned) if w.number)]
                self._diverge(
                    f"MuJoCo found {found} and {did} ({name}) in step {k - 1}, ending at t = {k * Ts:.3f} s; "
                    f"the run is void from there: {remedy}"
                )
                return
            if badqacc.number:
                self._diverge(f"MuJoCo found non-finite accelerations at t = {k * Ts:.3f} s")
            elif norm(qpos) <= MAX_ABS_Q and norm(qvel) <= MAX_ABS_QD:
                continue
            elif not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
                self._diverge(f"state became non-finite at t = {k * Ts:.3f} s")
            elif np.max(np.abs(qpos)) > MAX_ABS_Q or np.max(np.abs(qvel)) > MAX_ABS_QD:
                self._diverge(f"state left |q| <= {MAX_ABS_Q} rad, |qd| <= {MAX_ABS_QD} rad/s at t = {k * Ts:.3f} s")

    def _diverge(self, reason: str) -> None:
        self.status = "diverged"
        self.diverged_reason = reason
        # The last recorded sample is the last finite one; drop a partially written row.
        self._last_good = (self._buf["q"][self.k - 1].copy(), self._buf["qd"][self.k - 1].copy()) if self.k else (
            self.q0.copy(), self.qd0.copy())  # fmt: skip

    def run(self) -> RunLog:
        """Run to the end (or divergence) from the current step and return the log."""
        while not self.done:
            self.step(self.n_steps)
        return self.log

    @property
    def log(self) -> RunLog:
        """The samples recorded so far."""
        K = self.k
        if self.status == "ok":
            q_final, qd_final = self.data.qpos.copy(), self.data.qvel.copy()
        else:
            q_final, qd_final = self._last_good
        return RunLog(
            t=self.Ts * np.arange(K),
            q=self._buf["q"][:K].copy(),
            qd=self._buf["qd"][:K].copy(),
            q_d=self.ref.q[:K].copy(),
            qd_d=self.ref.qd[:K].copy(),
            tau_cmd=self._buf["tau_cmd"][:K].copy(),
            tau=self._buf["tau"][:K].copy(),
            compute_time=self._buf["compute_time"][:K].copy(),
            qp_iterations=self._buf["qp_iterations"][:K].copy(),
            q_final=q_final,
            qd_final=qd_final,
            limits=self.limits,
        )


def _check_within_mujoco(x: np.ndarray, name: str) -> None:
    """Refuse a start state entry beyond MuJoCo's mjMAXVAL (1e10): MuJoCo would reset the plant
    to its home pose at the first step (mjWARN_BADQPOS / mjWARN_BADQVEL).

    Raises:
        StateError: naming ``name``, the value and the bound.
    """
    if np.max(np.abs(x)) > mujoco.mjMAXVAL:
        raise StateError(
            f"{name} must lie within +-{mujoco.mjMAXVAL:g} (MuJoCo would reset a larger entry to the home "
            f"pose), got {np.array2string(x, precision=4)}"
        )
