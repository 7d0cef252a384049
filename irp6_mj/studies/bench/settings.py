"""What the bench runs: the controllers, the scenario, the sizes of a full and a quick bench."""

from __future__ import annotations

BENCH_CONTROLLERS = ("ctc-pd", "computed-torque", "mpc", "hybrid")
"""Controllers timed, in the order they run within a repeat."""
SCENARIO = "paper"
"""The scenario every run uses."""
RENDER_SIZE = (640, 480)
"""Image size [px] of the rendering measurement."""

FULL = {
    "repeats": 5,
    "dynamics_calls": 5000,
    "rne_calls": 100,
    "render_frames": 60,
    "yardstick_calls": 2000,
    "peer_steps": None,
    "peer_budget_s": 3.0,
    "peer_repeats": 2,
    "peer_max_iter": 1000,
    "duration_s": None,
}
"""Sizes of a full bench: repeats of everything, calls timed per repeat, frames per repeat."""
QUICK = {
    "repeats": 1,
    "dynamics_calls": 500,
    "rne_calls": 10,
    "render_frames": 5,
    "yardstick_calls": 100,
    "peer_steps": 10,
    "peer_budget_s": 0.02,
    "peer_repeats": 1,
    "peer_max_iter": 30,
    "duration_s": 1.5,
}
"""Sizes of ``--quick`` (a smoke test of the bench, not a measurement to quote). ``peer_steps``:
the QPs of the first steps only (None: the whole run); ``peer_budget_s``: a peer's pass
over them stops after this long [s] (the slow peers reach the first QPs only); ``peer_repeats``:
passes of each peer; ``peer_max_iter``: iteration limit of ProxQP and Clarabel;
``duration_s``: the runs stop after this long [s] (None: the scenario's whole duration; the
quick bench's 1.5 s hold the move and the limit phase)."""

LINEARISATION_MODES = ("initial", "current", "predicted")
"""The MPC's linearisations timed by ``mpc_step_us_by_linearisation``."""

STEP_KEY = {"ctc-pd": "ctc_pd_step_us", "computed-torque": "computed_torque_step_us", "mpc": "mpc_step_us",
        "hybrid": "hybrid_step_us"}  # fmt: skip
LABEL = {"ctc-pd": "CTC-PD", "computed-torque": "computed torque", "mpc": "MPC", "hybrid": "hybrid"}

LOCKSTEP_CHUNK = 50
"""Control steps a loop of :func:`~irp6_mj.studies.bench.timing.lockstep_rounds` runs before the next one takes over: short
enough that the loops' samples lie milliseconds apart, long enough that each runs on its own
warm caches but for its first few steps."""
LOCKSTEP_DYNAMICS_CALLS = 64
"""MuJoCo dynamics-terms calls timed after each chunk of the successive-linearisation loop in
:func:`~irp6_mj.studies.bench.timing.lockstep_rounds` (the step targets' yardstick): one at
each of the 64 states ``dynamics_terms_us`` is timed at."""
LOCKSTEP_DYNAMICS_WARM_UP = 16
"""Untimed calls before them: the loop's chunk has just run on the same core's caches."""
