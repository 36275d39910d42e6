"""selfplan from Python against the command line: the same figures and trace for every shipped
plan, simulate_many the same as one by one on any number of threads, bad input raising
selfplan.Error with the CLI's message, and a Scenario through pickle and a process pool.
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
