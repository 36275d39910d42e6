"""selfplan from Python against the command line: the same figures and trace for every shipped
plan, simulate_many the same as one by one on any number of threads, bad input raising
selfplan.Error with the CLI's message, a Scenario through pickle and a process pool, and
selfplan.plan (in process and on processes) giving `selfplan plan`'s plan file for a seed.
SELFPLAN_BIN names the CLI (default: target/debug/selfplan, else target/release/selfplan)."""
import json
import multiprocessing
import os
import pickle
import random
import subprocess
from pathlib import Path

import pytest
import selfplan

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ["step-5in", "walk-24in", "stairs-4x4in", "walk-48in-solar", "block", "boulder", "dem"]


def cli():
    for p in [os.environ.get("SELFPLAN_BIN"), ROOT / "target/debug/selfplan", ROOT / "target/release/selfplan"]:
        if p and Path(p).exists():
            return str(p)
    pytest.skip("no selfplan binary: cargo build --bin selfplan")


def shipped(stem):
    s = selfplan.Scenario.load(ROOT / f"scenarios/{stem}.toml")
    plan = json.loads((ROOT / f"plans/{stem}.json").read_text())
    return s, plan


@pytest.mark.parametrize("stem", SHIPPED)
def test_simulate_and_trace_are_the_clis(stem, tmp_path):
    s, plan = shipped(stem)
    e = s.simulate(plan["plan"])
    assert e.fitness == plan["fitness"]
    assert (e.executed, e.reached, e.energy, e.distance) == (plan["executed"], plan["reached"], plan["energy"], plan["distance"])
    out = tmp_path / "t.jsonl"
    r = subprocess.run([cli(), "verify", str(ROOT / f"scenarios/{stem}.toml"), str(ROOT / f"plans/{stem}.json"),
                        "--trace", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert s.trace(plan["plan"]) == [json.loads(line) for line in out.read_text().splitlines()]


def random_plans(s, n, seed):
    rng = random.Random(seed)
    ids = [i for i, _ in s.inventory]
    return [[rng.choice(ids) for _ in range(rng.randint(0, 120))] for _ in range(n)]


def key(e):
    return (e.executed, e.fitness, e.reached, e.energy, e.distance, e.stop, e.stop_detail, e.stop_module)


def test_simulate_many_is_one_by_one_on_any_threads():
    s, plan = shipped("step-5in")
    plans = random_plans(s, 80, 7) + [plan["plan"]]
    # Children of a plan share its beginning: the state store resumes them.
    plans += [plan["plan"][:k] + [1] for k in range(0, 150, 10)]
    one = [key(s.simulate(p)) for p in plans]
    for threads in [1, 2, 3, None]:
        assert [key(e) for e in s.simulate_many(plans, threads=threads)] == one


def test_the_inventory_and_filters_are_the_clis():
    s = selfplan.Scenario.load(ROOT / "scenarios/step-5in.toml")
    r = subprocess.run([cli(), "filters", str(ROOT / "scenarios/step-5in.toml")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    removed = s.filters()
    assert removed and all(d["level"] in ("task", "robot", "physics") and d["filter"] and d["reason"] for d in removed)
    for d in removed:
        assert f"{d['id']:03}" in r.stdout
    kept = {i for i, _ in s.inventory}
    assert kept.isdisjoint({d["id"] for d in removed})
    assert len(kept) + len(removed) == 66


def test_bad_input_raises_with_the_clis_message(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("this is not toml = = =\n")
    with pytest.raises(selfplan.Error) as ex:
        selfplan.Scenario.load(bad)
    r = subprocess.run([cli(), "filters", str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert str(ex.value).splitlines()[0] in r.stderr
    with pytest.raises(selfplan.Error, match="no-such.toml"):
        selfplan.Scenario.load(tmp_path / "no-such.toml")
    s = selfplan.Scenario.load(ROOT / "scenarios/step-5in.toml")
    with pytest.raises(selfplan.Error, match=r"plan\[1\] = 7: not a module id"):
        s.simulate([1, 7])
    with pytest.raises(selfplan.Error, match="threads = 0"):
        s.simulate_many([[1]], threads=0)
    with pytest.raises(TypeError):
        s.simulate(["one"])
    with pytest.raises(OverflowError):
        s.simulate([70000])
    assert isinstance(selfplan.Error("x"), ValueError)


def test_from_toml_reads_files_beside_base_dir():
    text = (ROOT / "scenarios/step-5in.toml").read_text()
    s = selfplan.Scenario.from_toml(text, ROOT / "scenarios")
    t = selfplan.Scenario.load(ROOT / "scenarios/step-5in.toml")
    assert s.sha256 == t.sha256
    plan = json.loads((ROOT / "plans/step-5in.json").read_text())["plan"]
    assert key(s.simulate(plan)) == key(t.simulate(plan))
    with pytest.raises(selfplan.Error, match="robot"):
        selfplan.Scenario.from_toml(text, "/nonexistent-dir")


def fitness_of(args):
    scenario, plan = args
    return scenario.simulate(plan).fitness


def test_a_scenario_pickles_and_crosses_processes():
    s, plan = shipped("walk-24in")
    t = pickle.loads(pickle.dumps(s))
    assert (t.name, t.sha256) == (s.name, s.sha256)
    assert key(t.simulate(plan["plan"])) == key(s.simulate(plan["plan"]))
    plans = random_plans(s, 8, 3) + [plan["plan"]]
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        got = pool.map(fitness_of, [(s, p) for p in plans])
    assert got == [s.simulate(p).fitness for p in plans]


# The plan file's fields that say what was found (not when or where it ran).
FOUND = ["plan", "executed", "fitness", "reached", "energy", "distance", "stop", "evaluations", "generations",
         "verified", "finished", "stop_reason", "islands", "seed", "reduced_inventory", "best_island"]


def cli_plan(tmp_path, stem, seed, *flags):
    out = tmp_path / f"{stem}-{seed}.json"
    r = subprocess.run([cli(), "plan", str(ROOT / f"scenarios/{stem}.toml"), "--seed", str(seed), "--quiet",
                        "--out", str(out), *flags], capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 1), r.stderr
    return json.loads(out.read_text())


@pytest.mark.parametrize("stem,seed", [("step-5in", 3), ("walk-24in", 2)])
def test_plan_in_process_is_the_clis_bit_for_bit(stem, seed, tmp_path):
    events = []
    r = selfplan.plan(ROOT / f"scenarios/{stem}.toml", seed=seed, progress=events.append)
    want = cli_plan(tmp_path, stem, seed, "--in-process")
    assert {k: r.file.get(k) for k in FOUND} == {k: want.get(k) for k in FOUND}
    assert r.reached and r.verified and r.plan == want["plan"] and r.evaluations == want["evaluations"]
    # The --progress events: a start, progress that never goes back, the plan file's end.
    assert events[0]["event"] == "start" and events[0]["seed"] == seed and events[0]["workers"] == 0
    assert events[-1] == {"event": "end", "evaluations": r.evaluations, "generations": r.generations,
                          "reached": True, "verified": True, "finished": True, "stop_reason": "goal",
                          "fitness": r.fitness, "executed": r.executed, "distance": r.distance,
                          "wall_s": r.wall_seconds}
    seen = [e["evaluations"] for e in events if e["event"] == "progress"]
    assert seen and seen == sorted(seen) and seen[-1] <= r.evaluations
    # The result is a plan file the CLI reads.
    r.save(tmp_path / "again.json")
    v = subprocess.run([cli(), "verify", str(ROOT / f"scenarios/{stem}.toml"), str(tmp_path / "again.json")],
                       capture_output=True, text=True, timeout=300)
    assert v.returncode == 0, v.stderr


def test_plan_on_processes_is_selfplan_plans(tmp_path):
    events = []
    r = selfplan.plan(ROOT / "scenarios/step-5in.toml", seed=4, in_process=False, workers=2, binary=cli(),
                      progress=events.append)
    assert r.mode == "deterministic" and r.file["workers"] == 2
    want = cli_plan(tmp_path, "step-5in", 4, "--workers", "2")
    assert {k: r.file.get(k) for k in FOUND} == {k: want.get(k) for k in FOUND}
    # The same seed in process: the same plan (determinism across layouts).
    inp = selfplan.plan(ROOT / "scenarios/step-5in.toml", seed=4)
    assert inp.plan == r.plan and inp.evaluations == r.evaluations and inp.fitness == r.fitness
    assert events[0]["event"] == "start" and events[0]["workers"] == 2 and events[-1]["event"] == "end"


def test_plan_from_toml_on_processes_uses_a_file_beside_the_robot(tmp_path):
    text = (ROOT / "scenarios/step-5in.toml").read_text() + "\n# edited in Python\n"
    s = selfplan.Scenario.from_toml(text, ROOT / "scenarios", "edited.toml")
    before = set((ROOT / "scenarios").iterdir())
    r = selfplan.plan(s, seed=2, in_process=False, binary=cli(), max_evaluations=400)
    assert r.file["scenario"]["sha256"] == s.sha256 and r.evaluations <= 400 + 160
    assert set((ROOT / "scenarios").iterdir()) == before  # the temporary scenario file is gone


def test_plan_budget_options_and_errors(tmp_path):
    s = selfplan.Scenario.load(ROOT / "scenarios/walk-24in.toml")
    small = selfplan.plan(s, seed=1, max_evaluations=300)
    assert small.stop_reason == "evaluations" and 300 <= small.evaluations < 300 + 4 * 40
    want = cli_plan(tmp_path, "walk-24in", 1, "--in-process", "--max-evaluations", "300")
    assert {k: small.file.get(k) for k in FOUND} == {k: want.get(k) for k in FOUND}
    for kwargs, msg in [({"islands": 0}, "--islands 0: must be within"),
                        ({"max_evaluations": 0}, "--max-evaluations 0: must be within"),
                        ({"threads": 2, "in_process": False}, "threads is for in_process=True"),
                        ({"workers": 2}, "workers and binary are for in_process=False"),
                        ({"in_process": False, "binary": "/nonexistent/selfplan"}, "not an executable")]:
        with pytest.raises(selfplan.Error, match=msg):
            selfplan.plan(s, **kwargs)
    with pytest.raises(selfplan.Error, match="--islands 0: must be within"):
        selfplan.plan(s, islands=0, in_process=False, binary=cli())


def test_a_progress_callable_that_raises_stops_the_search():
    seen = []

    def stop(e):
        seen.append(e["event"])
        if e["event"] == "progress":
            raise KeyError("enough")

    for in_process in (True, False):
        seen.clear()
        kw = {} if in_process else {"in_process": False, "binary": cli()}
        with pytest.raises(KeyError, match="enough"):
            selfplan.plan(ROOT / "scenarios/stairs-4x4in.toml", seed=1, progress=stop, **kw)
        assert seen == ["start", "progress"]
