import sys, json
from collections import defaultdict
for fn in sys.argv[1:]:
    rows = json.load(open(fn))
    cells = defaultdict(list)
    for r in rows: cells[(r["scenario"], r["linearisation"], r["T_ref"], r["psi_scale"])].append(r)
    npass = nok = 0
    for k, rs in cells.items():
        ex = [r for r in rs if r["form"] == "exact"]; pe = [r for r in rs if r["form"] == "penalty"]
        best = min(r["tracking_rad"] for r in pe)
        kept = [r for r in pe if r["violation_after_entry_rad"] <= 1e-3 and r["qp_fallbacks"] == 0]
        bestk = min((r["tracking_rad"] for r in kept), default=float("nan"))
        viol = max(r["violation_after_entry_rad"] for r in ex); tr = max(r["tracking_rad"] for r in ex)
        fb = sum(r["qp_fallbacks"] for r in ex)
        ok = viol <= 1e-3 and fb == 0 and tr <= 1.1 * best
        okk = viol <= 1e-3 and fb == 0 and (not kept or tr <= 1.1 * bestk)
        npass += ok; nok += okk
        ex_s = " ".join(f"{r['violation_tol']:.0e}:{r['violation_after_entry_rad']*1e3:.2f}/{r['tracking_rad']:.4f}" for r in ex)
        pe_s = " ".join(f"{r['slack_penalty']:.0e}:{r['violation_after_entry_rad']*1e3:.1f}/{r['tracking_rad']:.4f}" for r in pe)
        print(f"{k[0]:6s} {k[1]:9s} T={k[2]:<4g} x{k[3]:<3g} {'P' if ok else '-'}{'K' if okk else '-'} ratio {tr/best:.3f} ratio_kept {tr/bestk:.3f} | exact {ex_s} | pen {pe_s}")
    print(fn, "pass", npass, "pass vs limit-keeping penalty", nok, "of", len(cells))
