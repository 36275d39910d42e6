"""docs/peers/run.py, the side-by-side of DEAP, pygmo and selfplan: its statistics against known
values, our operators re-written for DEAP keeping their contracts (lengths within bounds, an
independent cut in each parent, one gene changed), the fixed-length encoding, and the script
end to end on a small budget (every method a row, the summary and the plot written).
Skipped when deap or pygmo is not installed (`.ci/run` installs both, pinned)."""
import csv
import importlib.util
import random
import subprocess
import sys
from pathlib import Path

import pytest
import selfplan

ROOT = Path(__file__).resolve().parents[2]
deap = pytest.importorskip("deap")
pygmo = pytest.importorskip("pygmo")


def load_run():
    spec = importlib.util.spec_from_file_location("peers_run", ROOT / "docs/peers/run.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


run = load_run()


def test_wilson_and_bootstrap_give_the_known_figures():
    lo, hi = run.wilson(7, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.3968, 0.8922)
    assert run.wilson(0, 10)[0] == 0.0 and round(run.wilson(0, 10)[1], 4) == 0.2775
    assert run.wilson(10, 10)[1] == pytest.approx(1.0)
    med, a, b = run.bootstrap_median([5.0, 1.0, 3.0, 9.0, 7.0])
    assert med == 5.0 and a <= med <= b and a >= 1.0 and b <= 9.0
    assert run.bootstrap_median([4.0]) == (4.0, 4.0, 4.0)


def test_draw_site_stays_within_and_leans_to_the_end():
    rng = random.Random(3)
    sites = [run.draw_site(50, 3.0, rng) for _ in range(4000)]
    assert min(sites) >= 0 and max(sites) <= 50
    assert sum(s >= 45 for s in sites) > 0.4 * len(sites)  # half the draws near the end
    uniform = [run.draw_site(50, 0.0, rng) for _ in range(4000)]
    assert sum(s >= 45 for s in uniform) < 0.2 * len(uniform)


def test_a_small_deap_run_counts_its_evaluations_and_stops_at_its_budget():
    s = selfplan.Scenario.load(ROOT / "scenarios/step-5in.toml")
    r = run.run_deap(s, 1, 1000, 1)
    mu = s.islands["count"] * s.ga["population"]
    assert not r["reached"] and 1000 <= r["evaluations"] < 1000 + mu
    assert r["executed"] >= 0 and r["best_fitness"] > 0
    # The same seed, the same run.
    assert run.run_deap(s, 1, 1000, 2) == r


def test_the_fixed_length_encoding_is_indices_into_the_reduced_inventory():
    s = selfplan.Scenario.load(ROOT / "scenarios/walk-24in.toml")
    p = run.PlanProblem(s)
    lb, ub = p.get_bounds()
    n = len(s.inventory)
    assert len(lb) == len(ub) == s.max_length == p.get_nix()
    assert set(lb) == {0} and set(ub) == {n - 1}
    x = [i % n for i in range(s.max_length)]
    plan = p.plan_of(x)
    assert plan[:n] == [i for i, _ in s.inventory]
    assert p.fitness(x) == [-s.simulate(plan).fitness] and p.count == 1
    c = run.PlanProblem(s, continuous=True)
    assert c.get_nix() == 0 and c.plan_of([n - 1e-12] * 3) == [s.inventory[-1][0]] * 3


def test_the_script_writes_a_row_per_method_and_seed(tmp_path):
    from test_selfplan import cli

    r = subprocess.run([sys.executable, str(ROOT / "docs/peers/run.py"), "--scenario",
                        str(ROOT / "scenarios/step-5in.toml"), "--seeds", "2", "--budget", "1500",
                        "--method-seeds", "pygmo-sade=1", "--bin", cli(), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "peers.csv")))
    got = sorted((row["method"], row["seed"]) for row in rows)
    want = sorted([(m, str(k)) for m in run.METHODS for k in (1, 2) if not (m == "pygmo-sade" and k == 2)])
    assert got == want
    for row in rows:
        assert set(run.COLUMNS) <= set(row) and row["budget"] == "1500"
        assert int(row["evaluations"]) > 0 and float(row["wall_s"]) > 0
        assert row["reached"] in ("True", "False")
        if row["reached"] == "False":
            assert int(row["evaluations"]) >= 1500
    md = (tmp_path / "peers.md").read_text()
    assert all(f"| step-5in | {m} |" in md for m in run.METHODS)
    svg = (tmp_path / "peers.svg").read_text()
    assert svg.startswith("<svg") and svg.count("<polyline") == 2 * len(run.METHODS)  # two ECDFs
    bad = subprocess.run([sys.executable, str(ROOT / "docs/peers/run.py"), "--scenario", "x.toml",
                          "--method", "nope", "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "nope" in bad.stderr
