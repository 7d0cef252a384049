"""Run acceptance cells for mpc: args scenario lin T_ref scale [forms]. Prints per run and the verdict."""
import sys, json, numpy as np
sys.path.insert(0, "/tmp/h2"); import patches  # noqa
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.mjcf import load_model
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.studies.acceptance import _cell_params, _row
base = parameter_set("paper"); plant = load_model()
def one(sc, lin, T, s, form, v, controller="mpc"):
    f = {"T_ref": T, "psi_scale": s, "form": form, ("violation_tol" if form=="exact" else "slack_penalty"): v}
    r = run(controller, get_scenario(sc), _cell_params(base, controller, lin, None, f), plant=plant)
    row = _row(r.metrics, None)
    return row, r.metrics["limit_violation_after_entry_rad"]
if __name__ == "__main__":
    sc, lin = sys.argv[1], sys.argv[2]
    T, s = float(sys.argv[3]), float(sys.argv[4])
    tols = [1e-5, 1e-4, 1e-3] if len(sys.argv) < 6 else [float(x) for x in sys.argv[5].split(",")]
    out = {}
    for v in tols:
        row, ae = one(sc, lin, T, s, "exact", v)
        print(f"{sc} {lin} T={T} x{s} tol={v:g}: viol {row['violation_after_entry_rad']*1e3:.3f} mrad track {row['tracking_rad']:.4f} fb {row['qp_fallbacks']} per-joint", [None if a is None else round(a*1e3,2) for a in ae], flush=True)
