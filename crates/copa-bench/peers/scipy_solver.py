"""Peer of the `solver` benchmark: the reference approach to CoPa's SE(3) constraint solve.

scipy.optimize.minimize(method='trust-constr') over 7 variables (quaternion x y z w, translation),
from the identity, minimising the paper's sum of absolute / norm losses plus 0.02 * |x - identity|
(the reference's regulariser), maxiter 10000, tol 1e-6.

usage: scipy_solver.py PROBLEMS.json OUT.json
PROBLEMS.json: {"problems": [{"terms": [{"weight": w, "term": {"type": ..., ...}}, ...]}, ...]}
OUT.json: {"results": [{"seconds": s, "x": [qx, qy, qz, qw, tx, ty, tz], "loss": l, "nit": n}, ...]}
"""

import json
import sys
import time
import warnings

import numpy as np
from scipy.optimize import minimize


def vec(v):
    return np.asarray(v, dtype=float).reshape(3)


def rotation(q):
    q = q / np.linalg.norm(q)
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_angle(q):
    q = q / np.linalg.norm(q)
    return 2.0 * np.arctan2(np.linalg.norm(q[:3]), abs(q[3]))


def compile_term(t):
    """Returns loss(R, t, q) for one term, with its data converted once."""
    kind = t["type"]
    g = {k: (vec(v) if isinstance(v, list) else v) for k, v in t.items() if k != "type"}
    if kind == "same_line":
        pa, va, pb, vb, s = g["pa"], g["va"], g["pb"], g["vb"], g["sign"]

        def f(R, tr, q):
            u = R @ va
            p = R @ pa + tr
            return (
                np.linalg.norm(np.cross(u, vb))
                + np.linalg.norm(np.cross(p - pb, vb))
                + np.linalg.norm(u - s * vb)
            )
    elif kind == "along":
        pa, pc, vb, d = g["pa"], g["pc"], g["vb"], g["distance"]

        def f(R, tr, q):
            e = R @ pa + tr - pc
            return abs(e @ vb - d) + np.linalg.norm(np.cross(e, vb))
    elif kind == "dot":
        va, vb, c = g["va"], g["vb"], g["cos"]

        def f(R, tr, q):
            return abs((R @ va) @ vb - c)
    elif kind == "cross":
        va, vb = g["va"], g["vb"]

        def f(R, tr, q):
            return np.linalg.norm(np.cross(R @ va, vb))
    elif kind == "match":
        va, vb = g["va"], g["vb"]

        def f(R, tr, q):
            return np.linalg.norm(R @ va - vb)
    elif kind == "plane_offset":
        pa, pb, n, o = g["pa"], g["pb"], g["n"], g["offset"]

        def f(R, tr, q):
            return abs((R @ pa + tr - pb) @ n - o)
    elif kind == "at_least":
        pa, pb, n, o = g["pa"], g["pb"], g["n"], g["offset"]

        def f(R, tr, q):
            return max(0.0, o - (R @ pa + tr - pb) @ n)
    elif kind == "distance":
        pa, pb, d = g["pa"], g["pb"], g["distance"]

        def f(R, tr, q):
            return abs(np.linalg.norm(R @ pa + tr - pb) - d)
    elif kind == "in_box":
        pa, lo, hi = g["pa"], g["min"], g["max"]

        def f(R, tr, q):
            p = R @ pa + tr
            return np.linalg.norm(np.maximum(lo - p, 0.0) + np.maximum(p - hi, 0.0))
    elif kind == "keep_orientation":

        def f(R, tr, q):
            return rotation_angle(q)
    elif kind == "max_rotation":
        a = g["angle"]

        def f(R, tr, q):
            return max(0.0, rotation_angle(q) - a)
    else:
        raise ValueError(f"unknown term type {kind}")
    return f


IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def solve(problem):
    terms = [(wt["weight"], compile_term(wt["term"])) for wt in problem["terms"]]

    def paper_loss(x):
        q = x[:4]
        R = rotation(q)
        tr = x[4:]
        return sum(w * f(R, tr, q) for w, f in terms)

    def objective(x):
        return paper_loss(x) + 0.02 * np.linalg.norm(x - IDENTITY)

    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(objective, IDENTITY.copy(), method="trust-constr", tol=1e-6, options={"maxiter": 10000})
    seconds = time.perf_counter() - start
    x = np.asarray(res.x, dtype=float)
    x[:4] /= np.linalg.norm(x[:4])
    return {"seconds": seconds, "x": x.tolist(), "loss": float(paper_loss(x)), "nit": int(res.nit)}


def main():
    with open(sys.argv[1]) as f:
        problems = json.load(f)["problems"]
    results = []
    for i, p in enumerate(problems):
        results.append(solve(p))
        if (i + 1) % 100 == 0:
            print(f"scipy: {i + 1}/{len(problems)}", file=sys.stderr, flush=True)
    with open(sys.argv[2], "w") as f:
        json.dump({"results": results}, f)


if __name__ == "__main__":
    main()
