"""Acceptance grid of the mpc rows under the patches; args: tag lin [scenarios]."""
import sys, json, time
sys.path.insert(0, "/tmp/h2"); import patches  # noqa
from irp6_mj.studies.acceptance import acceptance_grid, acceptance_cells
tag, lin = sys.argv[1], sys.argv[2]
scen = tuple(sys.argv[3].split(",")) if len(sys.argv) > 3 else ("paper", "limits")
t = time.time()
rows = acceptance_grid(scenarios=scen, variants=(("mpc", lin, None),))
json.dump(rows, open(f"/tmp/h2/rows_{tag}_{lin}.json", "w"))
for c in acceptance_cells(rows):
    print(f"{c['scenario']:6s} {lin:9s} T={c['T_ref']:<4g} x{c['psi_scale']:<3g} viol {c['violation_after_entry_rad']*1e3:7.3f} fb {c['qp_fallbacks']} track {c['tracking_rad']:.4f} best {c['best_penalty_tracking_rad']:.4f} ratio {c['tracking_ratio']:.3f} {'PASS' if c['passes'] else 'fail'}")
print("time", time.time() - t)
