#!/usr/bin/env python3
"""NOMAD 4 (MADS with the progressive barrier) as a peer of the chapter 7 learner.

It speaks the learner's side of the ask/tell protocol (planner/src/learn/asktell.rs, version 1)
so that `planner learn --bench` answers it exactly as it answers the learner: for each
evaluation NOMAD asks for, one line `{"ask":"experiment","point":[..]}` goes to stdout and one
reply `{"f":v,"g":[..]}` (feasible when every g_i >= 0) is read from stdin; the last line is
`{"done":true,"best":{"point":[..],"f":v}|null,"experiments":n}`.

Usage: nomad.py SPEC.json   (the learner's SPEC: lower, upper, n_constraints, budget, seed)
Needs PyNomadBBO (pip install PyNomadBBO). Exit code 3 when it is missing.
"""
import json
import sys

try:
    import PyNomad
except ImportError as e:  # the bench reports this and runs without the peer
    print(f"nomad peer: PyNomad is not installed ({e}); pip install PyNomadBBO", file=sys.stderr)
    sys.exit(3)


def main():
    if len(sys.argv) == 2 and sys.argv[1] == "--version":
        from importlib.metadata import version

        print(f"NOMAD (PyNomadBBO {version('PyNomadBBO')})")
        return 0
    if len(sys.argv) != 2:
        print("usage: nomad.py SPEC.json", file=sys.stderr)
        return 2
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    lower, upper = spec["lower"], spec["upper"]
    m, budget, seed = spec["n_constraints"], spec["budget"], spec.get("seed", 0)
    state = {"n": 0, "best": None}

    def blackbox(x):
        point = [x.get_coord(i) for i in range(len(lower))]
        sys.stdout.write(json.dumps({"ask": "experiment", "point": point}) + "\n")
        sys.stdout.flush()
        line = sys.stdin.readline()
        if not line:
            raise SystemExit("nomad peer: stdin closed")
        reply = json.loads(line)
        f, g = reply["f"], reply["g"]
        state["n"] += 1
        if all(v >= 0 for v in g) and (state["best"] is None or f < state["best"]["f"]):
            state["best"] = {"point": point, "f": f}
        # NOMAD's constraints are c(x) <= 0.
        x.setBBO(" ".join(repr(float(v)) for v in [f] + [-v for v in g]).encode())
        return 1

    x0 = [0.5 * (a + b) for a, b in zip(lower, upper)]
    params = [
        "BB_OUTPUT_TYPE OBJ" + " PB" * m,
        f"MAX_BB_EVAL {budget}",
        f"SEED {seed}",
        "DISPLAY_DEGREE 0",
    ]
    PyNomad.optimize(blackbox, x0, lower, upper, params)
    sys.stdout.write(json.dumps({"done": True, "best": state["best"], "experiments": state["n"]}) + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
