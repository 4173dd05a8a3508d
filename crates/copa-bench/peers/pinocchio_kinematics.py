"""Pinocchio peer of the `kinematics` benchmark.

Usage: pinocchio_kinematics.py URDF QFILE TCP_FRAME ROUNDS

Loads the same URDF as copa, locks the two finger joints (buildReducedModel), and times, over the
configurations in QFILE (one line of 7 joint values each):

- fk: pin.forwardKinematics(model, data, q) (all 7 joint placements; the TCP is a fixed frame on
  joint 7, one more SE(3) product that is not counted here);
- jac: pin.computeFrameJacobian(model, data, q, tcp, LOCAL_WORLD_ALIGNED) (FK plus the 6x7 Jacobian
  at the TCP).

Each is a Python loop of one call per configuration, timed in thread CPU time. To estimate the C++ cost, the time of a loop of
a near-free binding call with the same argument and return types is subtracted:
pin.isNormalized(model, q) for fk (numpy vector in, no work for revolute joints), and
pin.getFrameJacobian(model, data, tcp, LOCAL_WORLD_ALIGNED) for jac (returns the same 6x7 numpy
matrix). Raw per-call times and the empty-loop time are reported too. Prints one JSON object.
"""

import json
import statistics
import sys
import time

import numpy as np
import pinocchio as pin


def main():
    urdf, qfile, frame, rounds = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    full = pin.buildModelFromUrdf(urdf)
    lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    lock = [j for j in lock if j < full.njoints]
    model = pin.buildReducedModel(full, lock, pin.neutral(full))
    data = model.createData()
    tcp = model.getFrameId(frame)
    qs = [np.ascontiguousarray(q, dtype=float) for q in np.loadtxt(qfile, ndmin=2)]
    n = len(qs)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    fk = pin.forwardKinematics
    jac = pin.computeFrameJacobian
    get_jac = pin.getFrameJacobian
    try:
        is_norm = pin.isNormalized
        is_norm(model, qs[0])
    except Exception:  # an older or newer binding without it: fall back to the empty loop
        is_norm = None

    def t_empty():
        t0 = time.thread_time_ns()
        for q in qs:
            pass
        return (time.thread_time_ns() - t0) / n

    def t_fk():
        t0 = time.thread_time_ns()
        for q in qs:
            fk(model, data, q)
        return (time.thread_time_ns() - t0) / n

    def t_fk_base():
        if is_norm is None:
            return t_empty()
        t0 = time.thread_time_ns()
        for q in qs:
            is_norm(model, q)
        return (time.thread_time_ns() - t0) / n

    def t_jac():
        t0 = time.thread_time_ns()
        for q in qs:
            jac(model, data, q, tcp, lwa)
        return (time.thread_time_ns() - t0) / n

    def t_jac_base():
        t0 = time.thread_time_ns()
        for q in qs:
            get_jac(model, data, tcp, lwa)
        return (time.thread_time_ns() - t0) / n

    res = {k: [] for k in ("empty", "fk", "fk_base", "jac", "jac_base")}
    for _ in range(rounds):
        res["empty"].append(t_empty())
        res["fk"].append(t_fk())
        res["fk_base"].append(t_fk_base())
        res["jac"].append(t_jac())
        res["jac_base"].append(t_jac_base())
    med = {k: statistics.median(v) for k, v in res.items()}

    # The TCP poses of the first configurations, to check both sides model the same robot.
    poses = []
    for q in qs[:100]:
        pin.framesForwardKinematics(model, data, q)
        m = data.oMf[tcp]
        poses.append(np.concatenate([m.rotation.reshape(-1), m.translation]).tolist())

    print(json.dumps({
        "pinocchio_version": pin.__version__,
        "nq": model.nq,
        "empty_loop_ns": med["empty"],
        "fk_raw_ns": med["fk"],
        "fk_baseline_ns": med["fk_base"],
        "fk_baseline": "isNormalized" if is_norm is not None else "empty loop",
        "fk_ns": max(med["fk"] - med["fk_base"], 1.0),
        "jac_raw_ns": med["jac"],
        "jac_baseline_ns": med["jac_base"],
        "jac_ns": max(med["jac"] - med["jac_base"], 1.0),
        "tcp_poses": poses,
    }))


if __name__ == "__main__":
    main()
