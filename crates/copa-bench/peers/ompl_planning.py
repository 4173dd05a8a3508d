"""OMPL peer of the `planning` benchmark.

Usage: ompl_planning.py PROBLEMS_JSON

PROBLEMS_JSON (written by the Rust side) holds the planner settings and the problems:

    {"seed": 1, "range": 1.0, "segments_per_radian": 32.0, "time_limit": 1.0,
     "lower": [7 floats], "upper": [7 floats],
     "problems": [{"id": "box/0001", "scene": "<scene YAML path>",
                   "start": [7 floats], "goals": [[7 floats], ...],
                   "finger_opening": float or null}, ...]}

For each problem the scene is loaded into copa's own collision checker through the Python module
(`copa.PlanningScene`, fingers held at the problem's opening), and OMPL's RRTConnect plans over a 7-D RealVectorStateSpace bounded by the
joint limits. The state validity checker calls copa's `is_valid`, so both sides share the exact same
collision model and only the planner differs. OMPL's motion resolution is a fraction of the space's
largest extent; it is set so that edges are checked every 1 / segments_per_radian of joint-space
distance, like copa's planner.

Planning and simplification are timed in thread CPU time around `solve` and
`PathSimplifier.simplifyMax` respectively. Prints one JSON object per problem (one line each) and
a last line {"done": true, ...} with the OMPL version.
"""

import json
import os
import sys
import time

import copa
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou


def state_values(state, dim):
    return [state[i] for i in range(dim)]


def make_state(si, values):
    s = si.allocState()
    for i, v in enumerate(values):
        s[i] = float(v)
    return s


def path_length(points):
    total = 0.0
    for a, b in zip(points, points[1:]):
        total += sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5
    return total


def plan_one(problem, settings, lower, upper):
    dim = len(lower)
    scene = copa.PlanningScene.from_file(
        problem["scene"], finger_opening=problem.get("finger_opening")
    )
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, lower[i])
        bounds.setHigh(i, upper[i])
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    calls = [0]
    is_valid = scene.is_valid

    def valid(state):
        calls[0] += 1
        return is_valid(state[0:dim])

    si.setStateValidityChecker(valid)
    # OMPL checks an edge at steps of (resolution x largest extent) of joint-space distance.
    si.setStateValidityCheckingResolution(
        1.0 / settings["segments_per_radian"] / space.getMaximumExtent()
    )
    si.setup()
    pdef = ob.ProblemDefinition(si)
    keep = [make_state(si, problem["start"])]
    pdef.addStartState(keep[0])
    goal = ob.GoalStates(si)
    for g in problem["goals"]:
        keep.append(make_state(si, g))
        goal.addState(keep[-1])
    pdef.setGoal(goal)
    planner = og.RRTConnect(si)
    planner.setRange(settings["range"])
    planner.setProblemDefinition(pdef)
    planner.setup()

    ptc = ob.timedPlannerTerminationCondition(settings["time_limit"])
    t0 = time.thread_time_ns()
    status = planner.solve(ptc)
    plan_ns = time.thread_time_ns() - t0
    plan_calls = calls[0]
    solved = status.getStatus() == ob.PlannerStatus.PlannerStatusType.EXACT_SOLUTION
    out = {
        "id": problem["id"],
        "solved": bool(solved),
        "status": str(status.getStatus().name),
        "plan_us": plan_ns / 1e3,
        "validity_calls": plan_calls,
    }
    if solved:
        path = pdef.getSolutionPath()
        before = [state_values(s, dim) for s in path.getStates()]
        simplifier = og.PathSimplifier(si)
        t0 = time.thread_time_ns()
        simplifier.simplifyMax(path)
        out["simplify_us"] = (time.thread_time_ns() - t0) / 1e3
        after = [state_values(s, dim) for s in path.getStates()]
        out["length_before"] = path_length(before)
        out["length_after"] = path_length(after)
        out["path"] = before
        out["simplified"] = after
    return out


def main():
    with open(sys.argv[1], encoding="utf-8") as f:
        spec = json.load(f)
    ou.setLogLevel(ou.LOG_ERROR)
    ou.RNG.setSeed(int(spec["seed"]))
    lower, upper = spec["lower"], spec["upper"]
    settings = {k: spec[k] for k in ("range", "segments_per_radian", "time_limit")}
    for problem in spec["problems"]:
        try:
            out = plan_one(problem, settings, lower, upper)
        except copa.CopaError as e:
            out = {"id": problem["id"], "solved": False, "status": "error", "error": str(e)}
        print(json.dumps(out), flush=True)
    try:
        from importlib.metadata import version

        ompl_version = version("ompl")
    except Exception:  # a source build without metadata
        ompl_version = "unknown"
    print(json.dumps({"done": True, "ompl_version": ompl_version}), flush=True)
    sys.stdout.flush()
    # nanobind reports OMPL's objects that outlive the interpreter; skip that noise at exit.
    os._exit(0)


if __name__ == "__main__":
    main()
