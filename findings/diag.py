import sys
import sys, time, numpy as np
sys_path_hack = __import__("sys").path.insert(0, "/tmp/h2"); import patches  # noqa
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.mjcf import load_model
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.studies.acceptance import _cell_params
from irp6_mj.model.params import PAPER

sc_name, lin, T_ref, scale, form, val = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), sys.argv[5], float(sys.argv[6])
base = parameter_set("paper"); plant = load_model()
fields = {"T_ref": T_ref, "psi_scale": scale, "form": form, ("violation_tol" if form=="exact" else "slack_penalty"): val}
p = _cell_params(base, "mpc", lin, None, fields)
stages = []
def configure(ctrl):
    orig = ctrl.compute
    def compute(k, q, qd):
        u = orig(k, q, qd)
        s = ctrl.mpc.last_solution
        stages.append((k, None if s is None else s.stage, None if s is None else np.asarray(s.slack).copy()))
        return u
    ctrl.compute = compute
t=time.time()
r = run("mpc", get_scenario(sc_name), p, plant=plant, configure=configure)
m = r.metrics; log = r.log
print("time", time.time()-t, "track", m["tracking_clipped_rad"], "fb", m["qp_fallbacks"])
print("after entry", [None if v is None else round(v*1e3,3) for v in m["limit_violation_after_entry_rad"]])
print("rms clipped", [round(v,4) for v in m["rms_error_clipped_rad"]])
lim = log.limits
viol = np.maximum(log.q - lim.q_max, 0) + np.maximum(lim.q_min - log.q, 0)
inside = viol == 0
from collections import Counter
print(Counter(s[1] for s in stages))
for j in range(6):
    if not inside[:, j].any(): continue
    f = int(np.argmax(inside[:, j]))
    after = viol[f:, j]
    if after.max() > 1e-4:
        ks = np.flatnonzero(after > 1e-4) + f
        print(f"j{j+1} entry k={f}; >0.1mrad steps {ks[:5]}..{ks[-3:]} n={ks.size}, max {after.max()*1e3:.3f} at k={f+int(np.argmax(after))}")
        kmax = f+int(np.argmax(after))
        for k in range(max(f, kmax-6), min(len(stages), kmax+3)):
            print("  k", k, "q", log.q[k, j], "viol", viol[k, j]*1e3, "stage", stages[k][1], "slack", None if stages[k][2] is None else np.round(stages[k][2]*1e3,3), "tau", np.round(log.tau[k],1))
