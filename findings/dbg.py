import sys, os; sys.path.insert(0, "/tmp/h2"); import patches
import numpy as np, irp6_mj.control.mpc.soft_limits as sl
from collections import Counter
c = Counter(); orig = sl.StageSolvers.solve
def solve(self, key, problem):
    sol = orig(self, key, problem); c[(key if isinstance(key, str) else key[0], sol.ok)] += 1; return sol
sl.StageSolvers.solve = solve
from cell import one
print(one("paper", "initial", 0.0, 1.0, "exact", 1e-5)[1]); print(c)
