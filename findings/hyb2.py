from irp6_mj.control.sets import parameter_set
from irp6_mj.model.mjcf import load_model
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.studies.acceptance import _cell_params, _row
base = parameter_set("paper"); plant = load_model()
for sc, lin, cp, T, s in [("paper","initial","estimated",0.0,1.0), ("limits","predicted","predicted",0.2,10.0), ("limits","current","estimated",0.05,100.0)]:
    for tol in (1e-5, 1e-3):
        f = {"T_ref": T, "psi_scale": s, "form": "exact", "violation_tol": tol}
        r = _row(run("hybrid", get_scenario(sc), _cell_params(base, "hybrid", lin, cp, f), plant=plant).metrics, None)
        print(sc, lin, cp, T, s, tol, f"viol {r['violation_after_entry_rad']*1e3:.3f} mrad track {r['tracking_rad']:.4f} fb {r['qp_fallbacks']}", flush=True)
