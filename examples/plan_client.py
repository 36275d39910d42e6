#!/usr/bin/env python3
"""A client of `selfplan serve` with Zenoh's Python API (eclipse-zenoh, the 1.10 line).

    python3 examples/plan_client.py plan SCENARIO.toml [--seed N] [--out PLAN.json] [--option KEY=VALUE ...]
    python3 examples/plan_client.py replan SCENARIO.toml OLD_PLAN.json --executed K [--out NEW.json] ...
    python3 examples/plan_client.py cancel JOB
    python3 examples/plan_client.py view --job JOB --out index.html
    python3 examples/plan_client.py view SCENARIO.toml PLAN.json --out index.html

It sends the scenario's text inline (files it names must lie in the service's --allow-dir),
prints the job's status replies and its progress (published on selfplan/progress/<job>) on stderr,
and writes the plan file the service answers with; `view` writes the 3D viewer page of a plan the
service made (its job) or of a plan file sent in. Exit 0 with a plan, 1 when the service
answered with an error (printed), 2 for bad arguments, 3 when no answer came in --timeout.
"""
import argparse
import json
import sys
import zenoh


def session(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def value(text):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def ask(s, key, request, timeout, out):
    """Sends one request; returns the exit code."""
    job = {}

    def progress(sample):
        print(f"progress {sample.payload.to_string()}", file=sys.stderr, flush=True)

    subscriber = s.declare_subscriber("selfplan/progress/**", progress)
    plan = None
    # Every reply counts (the job's status, then its plan): no consolidation.
    replies = s.get(key, payload=json.dumps(request).encode(), timeout=timeout,
                    consolidation=zenoh.ConsolidationMode.NONE)
    for reply in replies:
        if reply.ok is None:
            print(f"error: {reply.err.payload.to_string()}", file=sys.stderr)
            subscriber.undeclare()
            return 1
        doc = json.loads(reply.ok.payload.to_string())
        if "status" in doc and "plan" not in doc:
            job.update(doc)
            print(f"job {doc['job']}: {doc['status']} (place {doc['place']})", file=sys.stderr, flush=True)
        else:
            plan = doc
    subscriber.undeclare()
    if plan is None:
        print(f"no plan within {timeout} s (job {job.get('job', '?')})", file=sys.stderr)
        return 3
    text = json.dumps(plan, indent=2)
    if out:
        with open(out, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    print(f"job {job.get('job', '?')}: reached {plan['reached']}, {plan['executed']} modules, "
          f"{plan['evaluations']} evaluations", file=sys.stderr)
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds to wait for the plan")
    sub = ap.add_subparsers(dest="command", required=True)
    for name in ("plan", "replan"):
        p = sub.add_parser(name)
        p.add_argument("scenario")
        if name == "replan":
            p.add_argument("old_plan")
            p.add_argument("--executed", type=int, required=True)
        p.add_argument("--seed", type=int, default=1)
        p.add_argument("--out")
        p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                       help="a plan option: islands=2, in_process=true, workers=1, ...")
    c = sub.add_parser("cancel")
    c.add_argument("job")
    v = sub.add_parser("view")
    v.add_argument("scenario", nargs="?")
    v.add_argument("plan", nargs="?")
    v.add_argument("--job")
    v.add_argument("--out", required=True)
    a = ap.parse_args()
    s = session(a.endpoint)
    try:
        if a.command == "cancel":
            # A query, so the service says what it did (a put on the same key works too).
            for reply in s.get(f"selfplan/cancel/{a.job}", timeout=10):
                if reply.ok is None:
                    print(f"error: {reply.err.payload.to_string()}", file=sys.stderr)
                    return 1
                print(f"job {a.job}: {reply.ok.payload.to_string()}", file=sys.stderr)
                return 0
            print(f"no answer from the service within 10 s", file=sys.stderr)
            return 3
        if a.command == "view":
            if a.job is not None:
                request = {"job": a.job}
            elif a.scenario and a.plan:
                request = {"scenario": open(a.scenario).read(), "path": a.scenario,
                           "plan": json.load(open(a.plan))["plan"]}
            else:
                print("view needs --job JOB, or SCENARIO and PLAN", file=sys.stderr)
                return 2
            for reply in s.get("selfplan/view", payload=json.dumps(request).encode(), timeout=a.timeout):
                if reply.ok is None:
                    print(f"error: {reply.err.payload.to_string()}", file=sys.stderr)
                    return 1
                with open(a.out, "w") as f:
                    f.write(reply.ok.payload.to_string())
                print(f"wrote {a.out}", file=sys.stderr)
                return 0
            print(f"no answer from the service within {a.timeout} s", file=sys.stderr)
            return 3
        # The scenario's text, and its path as given (relative to the service's --allow-dir,
        # where the files it names are looked for).
        request = {"scenario": open(a.scenario).read(), "path": a.scenario, "seed": a.seed}
        for opt in a.option:
            k, _, v = opt.partition("=")
            request[k] = value(v)
        if a.command == "replan":
            request["plan"] = json.load(open(a.old_plan))["plan"]
            request["executed"] = a.executed
        return ask(s, f"selfplan/{a.command}", request, a.timeout, a.out)
    finally:
        s.close()


if __name__ == "__main__":
    sys.exit(main())
