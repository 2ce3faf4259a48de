"""Solves three MPC problems with the compiled FATROP solver in a fresh process and prints, as JSON, the
BLASFEO libraries mapped and the solutions (tests/test_blasfeo.py runs it with and without the optimised one)."""

from __future__ import annotations

import json

from test_mpc_nlp import BIG, SMALL, params, rest_guess

from tracker_mpc import blasfeo
from tracker_mpc.nlp import MpcConfig, MpcNlp

PROBLEMS = [(BIG, None, None, (4.0, 1.0), [-4.0, 0.0, 0.3, 0.0, 0.0]),
            (BIG, SMALL, 12, (4.0, 1.0), [-1.0, 0.0, 0.0, 1.0, 0.0]),
            (SMALL, None, None, (1.5, 0.5), [0.5, 0.2, 1.0, 0.5, 0.2])]

if __name__ == "__main__":
    nlp = MpcNlp(MpcConfig(codegen=True))
    solutions = []
    for first, second, he, goal, x0 in PROBLEMS:
        sol = nlp.solve(params(x0, first, second, goal=goal, he=he), rest_guess(nlp, x0))
        solutions.append({"success": sol.success, "iterations": sol.iterations, "states": sol.states.tolist()})
    print(json.dumps({"compiled": nlp.compiled, "mapped": blasfeo.mapped_blasfeo(), "solutions": solutions}))
