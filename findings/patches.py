"""Experimental rules, switched on by environment variables."""
import os, numpy as np
import irp6_mj.control.mpc.core as core
import irp6_mj.control.mpc.soft_limits as sl
from irp6_mj.control.mpc.terms import default_problem

B = float(os.environ.get("BACKOFF", "0"))
G = float(os.environ.get("CONTRACT", "0"))  # 0: off; else per-step factor gamma

if B > 0:
    def dp(self):
        p = self.params.problem
        return default_problem(psi=self.psi, lam=self.lam, du_max=self.du_max, q_min=self.q_min + B, q_max=self.q_max - B,
                               slack_penalty=p.slack_penalty, slack_quadratic=p.slack_quadratic)
    core.LinearMpc.default_problem = dp
    core.LinearMpc.last_relaxation = property(lambda self: sl.relaxation(self._q_now, self.q_min + B, self.q_max - B))

if G > 0:
    orig_solve_relaxed = sl.solve_relaxed
    def relaxed_qp_c(qp, relax, gamma):
        out = qp.output_rows
        upper, lower = qp.upper.copy(), qp.lower.copy()
        f = gamma ** np.arange(1, qp.Np + 1)
        upper[out] += (f[:, None] * relax[0][None, :]).ravel()
        lower[out] -= (f[:, None] * relax[1][None, :]).ravel()
        return qp._replace(lower=lower, upper=upper)
    def solve_relaxed(qp, relax, solver="active-set", iterations=0, stages=None, **kw):
        stages = stages or sl.StageSolvers(solver)
        its = iterations
        if np.any(relax > 0.0):
            sol = stages.solve("relaxed-c", relaxed_qp_c(qp, relax, G))
            its += sol.iterations
            if sol.ok:
                v = qp.side_violation(sol.x)
                return sl.SoftSolution(sol.x, v.max(axis=0), True, sol.status, its, "relaxed", sol.lam, sides=v)
        return orig_solve_relaxed(qp, relax, solver, its, stages, **kw)
    sl.solve_relaxed = solve_relaxed
    import irp6_mj.control.mpc.varying as va, irp6_mj.control.mpc.fixed as fx
    va.solve_relaxed = solve_relaxed; fx.solve_relaxed = solve_relaxed

if os.environ.get("CLIPREF"):
    orig_set = core.LinearMpc.set_reference
    def set_reference(self, q_d, qd_d=None):
        q_d = np.array(q_d, dtype=float)
        m = float(os.environ.get("CLIPREF"))  # margin inside the limits [rad]
        q_d[:, self.joints] = np.clip(q_d[:, self.joints], self.q_min + m, self.q_max - m)
        orig_set(self, q_d, qd_d)
    core.LinearMpc.set_reference = set_reference

if os.environ.get("RELAXPEN"):
    from irp6_mj.control.mpc.slack_qps import penalty_qp
    W = float(os.environ.get("RELAXPEN"))  # penalty weight; <0: use the slack cost passed in
    orig_solve_relaxed2 = sl.solve_relaxed
    def solve_relaxed(qp, relax, solver="active-set", iterations=0, stages=None, **kw):
        stages = stages or sl.StageSolvers(solver)
        its = iterations
        if np.any(relax > 0.0):
            r = relax.max(axis=0)
            pen = W if W > 0 else (kw.get("penalty", 1e5) if W > -2 else -W * float(np.mean(np.diag(qp.H))))
            prob = penalty_qp(qp, pen, kw.get("quadratic", 1e3), sides=np.ones((2, qp.n), bool))
            nU = qp.n * qp.Nu
            upper = prob.upper.copy(); upper[nU:nU + qp.n] = np.where(r > 0, r + 1e-9, 0.0)
            prob = prob._replace(upper=upper)
            sol = stages.solve("relaxed-pen", prob)
            its += sol.iterations
            if sol.ok:
                x = sol.x[:nU]
                v = qp.side_violation(x)
                return sl.SoftSolution(x, v.max(axis=0), True, sol.status, its, "relaxed", sol.lam[:nU] if False else sol.lam, sides=v)
        return orig_solve_relaxed2(qp, relax, solver, its, stages, **kw)
    sl.solve_relaxed = solve_relaxed
    import irp6_mj.control.mpc.varying as va, irp6_mj.control.mpc.fixed as fx
    va.solve_relaxed = solve_relaxed; fx.solve_relaxed = solve_relaxed

if os.environ.get("TOLCAP"):
    cap = float(os.environ["TOLCAP"])
    orig_lv = sl.solve_least_violation
    def solve_least_violation(qp, solver="active-set", iterations=0, stages=None, **kw):
        kw["tolerance"] = min(kw.get("tolerance", 1e-5), cap)
        return orig_lv(qp, solver, iterations, stages, **kw)
    sl.solve_least_violation = solve_least_violation

if os.environ.get("CONTRACT_SMALL"):
    gam, thr = (float(x) for x in os.environ["CONTRACT_SMALL"].split(","))
    base_relaxed = sl.solve_relaxed
    def solve_relaxed(qp, relax, solver="active-set", iterations=0, stages=None, **kw):
        stages = stages or sl.StageSolvers(solver)
        small = (relax > 0) & (relax.max(axis=0) < thr)[None, :]
        if small.any():
            out = qp.output_rows
            f = gam ** np.arange(1, qp.Np + 1)
            r = np.where(small, 0.0, relax)  # small ones contract, large ones stay relaxed
            upper, lower = qp.upper.copy(), qp.lower.copy()
            upper[out] += (np.tile(r[0], qp.Np) + (f[:, None] * np.where(small, relax, 0)[0][None, :]).ravel())
            lower[out] -= (np.tile(r[1], qp.Np) + (f[:, None] * np.where(small, relax, 0)[1][None, :]).ravel())
            sol = stages.solve("relaxed-small", qp._replace(lower=lower, upper=upper))
            iterations += sol.iterations
            if sol.ok:
                v = qp.side_violation(sol.x)
                return sl.SoftSolution(sol.x, v.max(axis=0), True, sol.status, iterations, "relaxed", sol.lam, sides=v)
        return base_relaxed(qp, relax, solver, iterations, stages, **kw)
    sl.solve_relaxed = solve_relaxed
    import irp6_mj.control.mpc.varying as va, irp6_mj.control.mpc.fixed as fx
    va.solve_relaxed = solve_relaxed; fx.solve_relaxed = solve_relaxed
