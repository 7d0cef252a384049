"""Builds notebooks/irp6_stepping.ipynb (without outputs) with nbformat."""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

cells = []


def md(text: str) -> None:
    cells.append(new_markdown_cell(text.strip("\n")))


def code(text: str) -> None:
    cells.append(new_code_cell(text.strip("\n")))


md(r"""
# Stepping the IRp-6 controllers in MuJoCo

This notebook drives the three controllers of the paper (*Application of Linear MPC-CTC
Hybrid Controller to IRp_6 Robot*) a few control periods at a time through
`irp6_mj.simulation.stepping.Simulation`: it looks at the arm between steps, changes a gain
mid-run, hands the run from one controller to another, and ends with a short video. The
frames come from `irp6_mj.visual.recording.FrameRecorder`, which draws a `Simulation`.

* MuJoCo steps the plant (eq. 1); the controller runs every $T_s$ and its torque is
  held over the period (zero-order hold), saturated to eq. 5.
* Frames are rendered off-screen (`MUJOCO_GL=egl`, which also works on a CPU-only
  machine through Mesa's llvmpipe). The translucent arm is the **desired** pose $q_d$.
* The reading of every gap in the paper is in `docs/model.md` and `docs/reading-the-paper.md`.

Run it top to bottom; it takes well under two minutes on a laptop CPU.
""")

md(r"""
## 1. The plant: eq. 1

The rigid-body dynamics of the six-joint arm (Euler-Lagrange form) are

$$\tau = M(q)\,\ddot q + N(q, \dot q) + G(q) + F(q, \dot q) \qquad (1)$$

| symbol | meaning | unit |
|---|---|---|
| $q, \dot q, \ddot q \in \mathbb{R}^6$ | joint positions, velocities, accelerations | rad, rad/s, rad/s$^2$ |
| $\tau$ | joint torques (motor torque times gear ratio) | N m |
| $M(q)$ | inertia matrix, including the reflected rotor inertia $J_m \eta^2$ (Reading 5) | kg m$^2$ |
| $N(q, \dot q)$ | Coriolis and centrifugal torques | N m |
| $G(q)$ | gravity torques | N m |
| $F(q, \dot q)$ | friction torques | N m |

The torques are limited to $|\tau| \le [450, 250, 250, 67, 67, 67]$ N m (eq. 5).
`irp6_mj.model.dynamics.MujocoDynamics` reads $M, N, G, F$ out of MuJoCo (`mj_fullM`,
`qfrc_bias`, `qfrc_passive`); `irp6_mj.model.check.cross_check` compares them with an
independent analytic Newton-Euler model built from the paper's Tables 1 and 2.
""")

code(r"""
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")  # off-screen rendering without a display; before mujoco loads
NB_START = time.perf_counter()  # wall clock at the start [s]

import imageio_ffmpeg
import matplotlib.pyplot as plt
import mediapy
import numpy as np

from irp6_mj import (
    CROSS_CHECK_ABS_TOL,
    CROSS_CHECK_REL_TOL,
    PAPER,
    FrameRecorder,
    MujocoDynamics,
    ParameterError,
    Simulation,
    cross_check,
    load_model,
    parameter_set,
    with_overrides,
)

mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())  # the ffmpeg that imageio-ffmpeg ships

SCENARIO = "paper"       # q_int -> q_g in t_f = 1 s (Reading 11)
DURATION = 1.5           # simulated time of each run [s]: the 1 s move and 0.5 s of holding
CHUNK = 25               # control steps between looks at the arm [-] (25 x Ts = 0.25 s)
FRAME_W, FRAME_H = 320, 240  # size of the inline frames [px]
FPS = 20                 # video frames per simulated second [1/s]
CHECK_SAMPLES = 50       # random states of the dynamics cross-check [-]
JOINTS = [f"j{i + 1}" for i in range(6)]

# The paper's parameters; the MPC's QPs go to the dense active-set solver DAQP (the default),
# which solves the paper's ill-conditioned problem in a few iterations.
PARAMS = parameter_set("paper")
TS = PARAMS.Ts           # control period [s]
print(f"Ts = {TS} s, torque limits {PAPER.torque_limit} N m")
""")

code(r"""
model = load_model()
rows = cross_check(samples=CHECK_SAMPLES, seed=0)
print(f"MuJoCo vs analytic Newton-Euler at {CHECK_SAMPLES} random states:")
print(f"{'term':<5}{'max abs diff':>14}{'max rel diff':>14}  verdict")
for r in rows:
    print(f"{r.term:<5}{r.max_abs:>14.2e}{r.max_rel:>14.2e}  {'ok' if r.ok else 'DISAGREE'}")
assert all(r.ok for r in rows), "the two dynamics models disagree"
print(f"tolerance: {CROSS_CHECK_REL_TOL:g} relative, {CROSS_CHECK_ABS_TOL:g} absolute near zero")

lin = MujocoDynamics(model)(np.zeros(6), np.zeros(6))  # the linearisation point q0 = qd0 = 0
with np.printoptions(precision=3, suppress=True):
    print("diag M(q0) [kg m^2]:", np.diag(lin.M))
    print("G(q0)      [N m]   :", lin.G)
""")

md(r"""
## 2. CTC-PD: eq. 7

The paper's computed-torque PD is linearised at one point $q_0 = 0, \dot q_0 = 0$
(Reading 12): the model terms are constants and there is no feed-forward of
$\ddot q_d$,

$$\tau = M(q_0)\,\big(K_p\, e + K_v\, \dot e\big) + N(q_0, \dot q_0) + F(q_0, \dot q_0) + G(q_0),
\qquad e = q_d - q \qquad (7)$$

with $K_p = \mathrm{diag}(1300, 1350, 1550, 1100, 1100, 1300)$ 1/s$^2$ and
$K_v = \mathrm{diag}(27, 24, 25, 22, 24, 25)$ 1/s. At $\dot q_0 = 0$, $N_0$ and the
viscous part of $F_0$ vanish, so the controller is a PD loop scaled by a constant
inertia plus constant gravity compensation.

Below, the run advances `CHUNK` steps at a time; after each chunk we read the state and
render the arm.
""")

code(r"""
recorders: dict[Simulation, FrameRecorder] = {}  # one off-screen renderer per simulation


def look(sim: Simulation) -> np.ndarray:
    # One line about the current step, and the current frame.
    s = sim.snapshot()
    j = int(np.argmax(np.abs(s.error)))
    tau = "-" if s.tau is None else f"{np.max(np.abs(s.tau) / PAPER.torque_limit):.2f}"
    print(f"t = {s.t:4.2f} s  max |e| = {abs(s.error[j]):.3f} rad at {JOINTS[j]}  max |tau|/limit = {tau}")
    if sim not in recorders:
        recorders[sim] = FrameRecorder(sim)
    return recorders[sim].render(FRAME_W, FRAME_H)


ctc = Simulation.from_scenario(SCENARIO, "ctc-pd", PARAMS, duration=DURATION)
frames = [look(ctc)]
for _ in range(4):
    ctc.step(CHUNK)
    frames.append(look(ctc))
mediapy.show_images(frames, columns=5, titles=[f"t = {i * CHUNK * TS:.2f} s" for i in range(len(frames))])
""")

code(r"""
def plot_run(log, title: str, events=(), joints=range(6)):
    # Tracking error e = q_d - q [rad] and applied torque / limit [-] over time.
    fig, (ax_e, ax_u) = plt.subplots(1, 2, figsize=(11, 3.2), constrained_layout=True)
    for j in joints:
        ax_e.plot(log.t, log.q_d[:, j] - log.q[:, j], label=JOINTS[j])
        ax_u.plot(log.t, log.tau[:, j] / PAPER.torque_limit[j], label=JOINTS[j])
    for ax in (ax_e, ax_u):
        for ev in events:
            ax.axvline(ev.t, color="k", ls="--", lw=0.8)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    ax_e.set_ylabel("e = q_d - q [rad]")
    ax_u.set_ylabel("tau / tau_max [-]")
    ax_u.legend(ncol=3, fontsize=8)
    fig.suptitle(title)
    plt.show()


ctc.run()  # the rest of the run in one go
plot_run(ctc.loop.log, "CTC-PD (eq. 7), paper gains")
m = ctc.metrics()
print("RMS error [rad]:", np.round(m["rms_error_rad"], 4))
print("saturated fraction of steps:", np.round(m["saturation_fraction"], 2))
""")

md(r"""
Joint 4 has to turn by $\pi$ in 1 s against a 67 N m limit: its PD command saturates
for most of the move, so its error is far larger than the others'. Joints 1, 5 and 6
stay inside their torque limits and track to about 0.01 rad.
""")

md(r"""
## 3. Linear MPC: eq. 8-13

The MPC predicts with the linear model at $q_0$ (Reading 14), $x = [q; \dot q]$,

$$\dot x = \begin{bmatrix} 0 & I \\ 0 & 0 \end{bmatrix} x +
\begin{bmatrix} 0 \\ M_0^{-1} \end{bmatrix} \big(u - N_0 - G_0 - F_0 + d\big), \qquad y = [I\;\; 0]\, x,$$

discretised by zero-order hold at $T_s$, with $d$ an estimated input disturbance
(offset-free MPC, Reading 17). Every $T_s$ it minimises over the input increments
$\Delta U = [\Delta u(k), \dots, \Delta u(k+N_u-1)]$ (eq. 12, Reading 15)

$$\min_{\Delta U}\; J = \sum_{p=1}^{N_p} \big\| q_{ref}(k+p) - y(k+p) \big\|^2_{\psi}
 + \sum_{p=0}^{N_u-1} \big\| \Delta u(k+p) \big\|^2_{\lambda}$$

subject to

$$U_{min} \le U(k-1) + J\,\Delta U \le U_{max}, \qquad
-\Delta U_{max} \le \Delta U \le \Delta U_{max}, \qquad
q_{min} \le Y^{prd}(k) \le q_{max}$$

where $J$ is the block lower-triangular matrix of identities (the inputs are sums of
increments), $U$ the torque limits of eq. 5 and $q_{min}, q_{max}$ Table 1's joint
limits (kept whenever a plan can keep them; when none can, as the paper's start with
$q_4 = -\pi$, violated by the least possible amount). The reference trajectory
$q_{ref}(k+p) = q_d(k+p) - \alpha^p (q_d(k) - q(k))$, $\alpha = e^{-T_s/T_{ref}}$,
$T_{ref} = 1$ s (Reading 16); by default (`mpc.reference = "clipped"`, Reading 24) $q_d$
and the start $q(k)$ are first projected onto Table 1, so the cost never asks for a
position beyond a limit. The paper's tuning is $N_p = 40$, $N_u = 6$,
$\psi = [600, 600, 700, 1000, 1000, 2000]$ 1/rad$^2$,
$\lambda = [1, 10, 30, 200, 100, 100] \cdot 10^{-6}$ 1/(N m)$^2$ (Reading 18).
Only the first increment is applied; the problem is solved again at the next step.
""")

code(r"""
mpc = Simulation.from_scenario(SCENARIO, "mpc", PARAMS, duration=DURATION)
frames = [look(mpc)]
for _ in range(4):
    mpc.step(CHUNK)
    log = mpc.loop.log
    recent = slice(-CHUNK, None)
    print(f"    last {CHUNK} steps: QP solved in {np.count_nonzero(log.qp_iterations[recent])}, "
          f"max {log.qp_iterations[recent].max()} iterations, "
          f"controller time {1e3 * log.compute_time[recent].mean():.2f} ms/step")
    frames.append(look(mpc))
mediapy.show_images(frames, columns=5, titles=[f"t = {i * CHUNK * TS:.2f} s" for i in range(len(frames))])
mpc.run()
plot_run(mpc.loop.log, "linear MPC (eq. 8-13), paper tuning")
print("RMS error [rad]:", np.round(mpc.metrics()["rms_error_rad"], 4))
""")

md(r"""
## 4. The hybrid: eq. 14

The hybrid gives the positioning joints 1-3 to CTC-PD (eq. 7 with the $3 \times 3$
block of $M_0$ and the first three entries of $N_0, G_0, F_0$) and the wrist joints
4-6, whose constraints matter most, to the MPC:

$$\tau(k) = \begin{bmatrix} u_{pd}(k) \\ u_{mpc}(k) \end{bmatrix}, \qquad
u_{pd} = [u_1; u_2; u_3] \text{ from (7)}, \quad u_{mpc} = [u_4; u_5; u_6] \text{ from (10-13)} \qquad (14)$$

with $K_p = [1700, 1700, 20000]$, $K_v = [48, 48, 56]$, $\psi = [800, 700, 1000]$,
$\lambda = [100, 200, 500] \cdot 10^{-6}$, $N_p = 40$, $N_u = 6$ (Reading 19; the
$K_{p,3} = 20000$ may be a misprint, and is run as published). The split is a
parameter (`hybrid.pd_joints`).
""")

code(r"""
hyb = Simulation.from_scenario(SCENARIO, "hybrid", PARAMS, duration=DURATION)
frames = [look(hyb)]
for _ in range(4):
    hyb.step(CHUNK)
    frames.append(look(hyb))
mediapy.show_images(frames, columns=5, titles=[f"t = {i * CHUNK * TS:.2f} s" for i in range(len(frames))])
hyb.run()
plot_run(hyb.loop.log, "hybrid (eq. 14): CTC-PD on j1-j3, MPC on j4-j6")

print(f"{'':<10}" + "".join(f"{j:>9}" for j in JOINTS) + "   RMS error [rad]")
for name, sim in (("ctc-pd", ctc), ("mpc", mpc), ("hybrid", hyb)):
    print(f"{name:<10}" + "".join(f"{v:9.4f}" for v in sim.metrics()["rms_error_rad"]))
""")

md(r"""
With the published $K_{p,3} = 20000$, look at joint 3's torque: Reading 19 estimates
$\omega_n T_s \approx 1.4$ for that loop, close to the stability limit of a sampled PD
loop, so its command chatters between the eq. 5 limits. Section 5 shows how to change a
gain between steps, e.g. `sim.set_params(gains__kp=[1700, 1700, 2000])` on the hybrid.
""")

md(r"""
## 5. Changing a gain mid-run

`Simulation.set_params` changes parameters between two steps. The whole parameter set
is validated exactly as at construction (`irp6_mj.control.overrides.with_overrides`): a bad value
raises `ParameterError` and leaves the simulation as it was. Keyword arguments name
fields of the running controller (`kp=...` for CTC-PD, `psi=...` or `Np=...` for the
MPC); dotted keys (`{"hybrid.gains.kp": [...]}`) reach any controller.

Two CTC-PD runs start identically; at $t = 0.4$ s one of them has its $K_p$ divided
by 4. Without feed-forward of $\ddot q_d$ each joint's error obeys roughly
$\ddot e + K_v \dot e + K_p e \approx \ddot q_d$, so for a slowly varying $\ddot q_d$
the error is about $\ddot q_d / K_p$: on the joints that stay inside their torque
limits it should grow by about the factor 4 once the change acts.
""")

code(r"""
T_CHANGE = 0.4     # time of the gain change [s]
KP_FACTOR = 0.25   # new Kp / paper Kp [-]
FREE = [0, 4, 5]   # joints 1, 5, 6: never saturated in this move

base = Simulation.from_scenario(SCENARIO, "ctc-pd", PARAMS, duration=DURATION)
base.run()

soft = Simulation.from_scenario(SCENARIO, "ctc-pd", PARAMS, duration=DURATION)
soft.step_until(T_CHANGE)
try:
    soft.set_params(kp=[-1.0] * 6)  # rejected: gains must be >= 0
except ParameterError as exc:
    print("rejected:", exc)
print("still the paper gains:", soft.loop.controller.gains.kp)
soft.set_params(kp=list(KP_FACTOR * np.asarray(PARAMS.ctc_pd.kp)))
print("from t =", soft.loop.time, "s on:", soft.loop.controller.gains.kp)
soft.run()
print("events:", soft.events)

fig, axes = plt.subplots(1, len(FREE), figsize=(11, 3), constrained_layout=True, sharex=True)
for ax, j in zip(axes, FREE, strict=True):
    ax.plot(base.loop.log.t, 1e3 * (base.loop.log.q_d[:, j] - base.loop.log.q[:, j]), label="paper Kp")
    ax.plot(soft.loop.log.t, 1e3 * (soft.loop.log.q_d[:, j] - soft.loop.log.q[:, j]), label=f"Kp x {KP_FACTOR} from {T_CHANGE} s")
    ax.axvline(T_CHANGE, color="k", ls="--", lw=0.8)
    ax.set_title(JOINTS[j])
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
axes[0].set_ylabel("e = q_d - q [mrad]")
axes[0].legend(fontsize=8)
plt.show()

after = base.loop.log.t >= T_CHANGE
rms = lambda log: np.sqrt(np.mean((log.q_d[after] - log.q[after]) ** 2, axis=0))  # noqa: E731
print("RMS error after the change, soft / paper:", np.round(rms(soft.loop.log)[FREE] / rms(base.loop.log)[FREE], 2))
""")

md(r"""
## 6. Handing the run to another controller

`Simulation.set_controller` builds the new controller from the current parameter set
and attaches it at the current step, starting from the torque applied in the last
step (its $u(k-1)$, which the MPC's increments build on). The plant state and the log
continue. Here CTC-PD starts the move and the hybrid takes over at $t = 0.5$ s.
""")

code(r"""
T_SWAP = 0.5  # time of the controller swap [s]

swap = Simulation.from_scenario(SCENARIO, "ctc-pd", PARAMS, duration=DURATION)
swap.step_until(T_SWAP)
swap.set_controller("hybrid")
frames = [look(swap)]
swap.step(CHUNK)
frames.append(look(swap))
mediapy.show_images(frames, columns=2, titles=["at the swap", f"{CHUNK * TS:.2f} s later"])
swap.run()
plot_run(swap.loop.log, f"CTC-PD, then the hybrid from t = {T_SWAP} s", events=swap.events)
print("controller:", swap.metrics()["controller"], " events:", swap.events)
""")

md(r"""
## 7. Beyond the paper: where the MPC's model is linearised

The paper linearises once, at $q_0 = \dot q_0 = 0$ (`mpc.linearisation = "initial"`).
`"current"` takes $M, N, G, F$ from MuJoCo at the measured state every step and holds
them over the horizon; `"predicted"` (successive linearisation, the paper's refs. 13-14)
evaluates them along the trajectory the previous plan predicted, so the model varies
over the horizon. The output limits are exact in each (`mpc.soft_limits = "exact"`).
Same scenario, the three modes side by side; `irp6 beyond` sweeps them against
$T_{ref}$ (REPRODUCTION.md, "Beyond the paper").
""")

code(r"""
from irp6_mj import run

for mode in ("initial", "current", "predicted"):
    p = with_overrides(PARAMS, {"mpc.linearisation": mode})
    m = run("mpc", SCENARIO, p).metrics
    after = [v for v in m["limit_violation_after_entry_rad"] if v is not None]
    print(f"{mode:9s}  RMS error [mrad] " + " ".join(f"{1e3 * e:7.1f}" for e in m["rms_error_rad"])
          + f"   worst violation after entry {1e3 * max(after):.3g} mrad"
          + f"   step median {m['controller_time_us']['median']:.0f} us   fallbacks {m['qp_fallbacks']}")
""")

md(r"""
## 8. A short video

`FrameRecorder.record` steps the run and captures a frame whenever the simulation time
passes the next frame time ($1/\mathrm{FPS}$ apart), so the video plays in real time
whatever $T_s$ is. The translucent arm is the desired pose.
""")

code(r"""
video = Simulation.from_scenario(SCENARIO, "hybrid", PARAMS, duration=DURATION)
recorders[video] = FrameRecorder(video)
clip = recorders[video].record(fps=FPS, width=FRAME_W, height=FRAME_H)
print(f"{len(clip)} frames of {clip[0].shape}, {video.loop.time:.2f} s simulated")
mediapy.show_video(clip, fps=FPS)
for rec in recorders.values():
    rec.close()  # free the off-screen GL contexts
print(f"notebook ran in {time.perf_counter() - NB_START:.1f} s")
""")

nb = new_notebook(cells=cells)
nb.metadata["kernelspec"] = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}
nb.metadata["language_info"] = {"name": "python"}
out = Path(sys.argv[1] if len(sys.argv) > 1 else "notebooks/irp6_stepping.ipynb")
out.parent.mkdir(parents=True, exist_ok=True)
nbformat.validate(nb)
nbformat.write(nb, str(out))
print(f"wrote {out}: {len(cells)} cells")
