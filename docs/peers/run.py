"""selfplan's islands side by side with DEAP and pygmo on the same simulator (issue 30).

    python docs/peers/run.py --method deap,pygmo,selfplan --scenario scenarios/walk-24in.toml \\
        --seeds 10 --out DIR

writes DIR/peers.csv (a row per run), DIR/peers.md (success rate with its Wilson interval,
evaluations and wall time to success with bootstrap intervals of the median) and DIR/peers.svg
(success rate and the ECDF of evaluations to success per method). Every method evaluates plans
with the same simulator (the `selfplan` Python package) and the same budget of evaluations (the
scenario's `[stop] max_evaluations`, or --budget); each seed runs every method back to back, so the
machine's speed hits them alike.

Methods:
  deap                 DEAP 1.4 `eaMuPlusLambda` on variable-length lists of module ids, with
                       selfplan's operators written as DEAP operators: crossover with an independent
                       cut in each parent, one-gene mutation (plus insertion and deletion at the
                       scenario's rates), cuts and sites drawn near where the plan stopped
                       (`focus`, `tail_mean`), tournament selection of the scenario's size;
                       mu = lambda = islands x population; plans evaluated by `simulate_many`
                       on every core with the incremental state store.
  pygmo                pygmo 2.20: an archipelago of `islands` mp_islands (processes) of `sga`
                       (single-point crossover, uniform mutation, tournament of the scenario's
                       size), pygmo's ring topology and its migration (best in, worst out) at
                       each evolve of `interval` generations. Encoding: a fixed-length integer
                       vector of `max_length` genes, each an index into the reduced inventory;
                       the plan is all of them (the simulation stops at the goal or the first
                       violated constraint, so the genes after it are never looked at).
  pygmo-sade           the same archipelago of `sade` (self-adaptive differential evolution) on
                       the continuous relaxation of the encoding (a gene is floor(x)).
  pygmo-gaco           the same archipelago of `gaco` (extended ant colony, mixed-integer) with
                       its memory kept between evolves and pygmo's batch fitness evaluation
                       (`bfe`: a generation's plans in one `simulate_many`).
  selfplan             `selfplan plan`: island and sim-worker processes (the binary: --bin,
                       $SELFPLAN_BIN, PATH, or this checkout's target/release, target/debug),
                       through `selfplan.plan(in_process=False)`.
  selfplan-in-process  `selfplan plan --in-process`, through `selfplan.plan()`.

Evaluations to success count every plan evaluated until the end of the generation in which a
plan first reached the goal (all islands together), the way selfplan's plan file counts them;
wall time to success runs from the start of the run (process pools excepted: pygmo's pool is
started once before all runs) to the end of that generation (for pygmo, the end of the evolve
that found it: pygmo's algorithms have no stop at a goal). A run that does not reach the goal
within the budget is a failure with its evaluations spent.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import random
import sys
import time
from pathlib import Path

import selfplan

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from stats import bootstrap_median, wilson  # noqa: E402  (docs/stats.py)

METHODS = ["deap", "pygmo", "pygmo-sade", "pygmo-gaco", "selfplan", "selfplan-in-process"]
COLUMNS = ["scenario", "method", "seed", "reached", "evaluations", "wall_s", "evaluations_spent",
           "wall_total_s", "best_fitness", "executed", "distance", "generations", "budget", "settings"]


# ---------------------------------------------------------------- selfplan's operators, in Python


def draw_site(last, tail_mean, rng):
    """A site in 0..=last: half uniform, half `g` before `last`, g ~ Exp(tail_mean) (island/src/ops.rs)."""
    if tail_mean <= 0 or rng.random() < 0.5:
        return rng.randint(0, last)
    u = rng.uniform(sys.float_info.epsilon, 1.0)
    back = math.floor(-tail_mean * math.log(u))
    return 0 if back >= last else last - back


class Solved(Exception):
    """Raised by the evaluator at the end of the batch in which a plan reached the goal."""


class Spent(Exception):
    """Raised by the evaluator when the budget is spent."""


def run_deap(sc, seed, budget, threads, cxpb=0.3, mutpb=0.7, lam=1):
    from deap import algorithms, base, creator, tools

    ga, isl = sc.ga, sc.islands
    genes = [i for i, _ in sc.inventory]
    rng = random.Random(seed)
    random.seed(seed)  # eaMuPlusLambda's own draws (varOr) use the random module
    lo, hi = ga["min_length"], ga["max_length"]
    focus, tail = ga["focus"], ga["tail_mean"] if ga["focus"] else 0.0
    if not hasattr(creator, "PlanFitness"):
        creator.create("PlanFitness", base.Fitness, weights=(1.0,))
        creator.create("Plan", list, fitness=creator.PlanFitness, executed=0)

    def last(ind, extra=0):
        # Where changes can matter: the executed prefix and the module that stopped it.
        return min(ind.executed, len(ind) - 1 + extra) if focus else len(ind) - 1 + extra

    def individual():
        n = rng.randint(ga["init_min_length"], ga["init_max_length"])
        return creator.Plan(rng.choice(genes) for _ in range(n))

    def mate(a, b):
        for _ in range(16):
            c1 = draw_site(last(a, 1), tail, rng)
            c2 = draw_site(last(b, 1), tail, rng)
            if lo <= c1 + len(b) - c2 <= hi and lo <= c2 + len(a) - c1 <= hi:
                a[c1:], b[c2:] = b[c2:], a[c1:]
                break
        return a, b

    def mutate(ind):
        ind[draw_site(last(ind), tail, rng)] = rng.choice(genes)
        if rng.random() < ga["insert_rate"] and len(ind) < hi:
            ind.insert(draw_site(last(ind, 1), tail, rng), rng.choice(genes))
        if rng.random() < ga["delete_rate"] and len(ind) > lo:
            del ind[draw_site(last(ind), tail, rng)]
        return (ind,)

    state = {"evaluations": 0, "generations": 0, "best": None}

    def evaluate_all(_evaluate, inds):
        inds = list(inds)
        results = sc.simulate_many([list(i) for i in inds], threads=threads)
        state["evaluations"] += len(inds)
        state["generations"] += 1
        for ind, e in zip(inds, results):
            ind.executed = e.executed
            if state["best"] is None or e.fitness > state["best"].fitness:
                state["best"] = e
        if any(e.reached for e in results):
            raise Solved()
        if state["evaluations"] >= budget:
            raise Spent()
        return [(e.fitness,) for e in results]

    def clone(ind):
        # DEAP's default clone is deepcopy, 80% of the run's time on plans of ~200 genes
        # (profiled); a plan is a flat list of ints, so a shallow copy is the same copy.
        c = creator.Plan(ind)
        c.executed = ind.executed
        if ind.fitness.valid:
            c.fitness.values = ind.fitness.values
        return c

    tb = base.Toolbox()
    tb.register("clone", clone)
    tb.register("mate", mate)
    tb.register("mutate", mutate)
    tb.register("select", tools.selTournament, tournsize=ga["tournament"])
    tb.register("evaluate", lambda ind: None)  # evaluate_all evaluates whole batches
    tb.register("map", evaluate_all)
    mu = isl["count"] * ga["population"]
    reached = False
    try:
        algorithms.eaMuPlusLambda([individual() for _ in range(mu)], tb, mu=mu, lambda_=lam * mu, cxpb=cxpb,
                                  mutpb=mutpb, ngen=10**9, verbose=False)
    except Solved:
        reached = True
    except Spent:
        pass
    b = state["best"]
    return dict(reached=reached, evaluations=state["evaluations"], generations=state["generations"],
                best_fitness=b.fitness, executed=b.executed, distance=b.distance,
                settings=f"mu={mu} lambda={lam * mu} cxpb={cxpb} mutpb={mutpb} tournament={ga['tournament']} "
                         f"insert={ga['insert_rate']} delete={ga['delete_rate']} focus={focus} tail_mean={tail}")


# ---------------------------------------------------------------- pygmo


class PlanProblem:
    """A plan as a fixed-length vector of `max_length` genes, each an index into the reduced
    inventory (integers for sga; for sade, reals whose floor is the index). Minimises -fitness.
    Counts its evaluations and the count at which a plan first reached the goal."""

    def __init__(self, scenario, continuous=False):
        self.scenario = scenario
        self.genes = [i for i, _ in scenario.inventory]
        self.length = scenario.max_length
        self.continuous = continuous
        self.count = 0
        self.reached_at = None
        self.best = None

    def get_bounds(self):
        n = len(self.genes)
        return [0] * self.length, [n - (1e-9 if self.continuous else 1)] * self.length

    def get_nix(self):
        return 0 if self.continuous else self.length

    def get_name(self):
        return f"selfplan {self.scenario.name}"

    def plan_of(self, x):
        n = len(self.genes)
        return [self.genes[min(int(v), n - 1)] for v in x]

    def fitness(self, x):
        # One plan at a time (sga and sade ask so), through the incremental state store: a child
        # resumes from the states of the plans before it that share its beginning.
        return [self.record(self.scenario.simulate_many([self.plan_of(x)], threads=1)[0])]

    def record(self, e):
        """Counts an evaluation, notes the first reach and the best; -fitness, pygmo's."""
        self.count += 1
        if e.reached and self.reached_at is None:
            self.reached_at = self.count
        if self.best is None or e.fitness > self.best[0]:
            self.best = (e.fitness, e.executed, e.distance)
        return -e.fitness


class BatchPlanProblem(PlanProblem):
    """`PlanProblem` with pygmo's batch fitness: a generation's plans in one `simulate_many`
    (for the algorithms that take a `bfe`: gaco). One thread: the island processes fill the
    cores."""

    def batch_fitness(self, dvs):
        import numpy as np

        xs = np.asarray(dvs).reshape(-1, self.length)
        evals = self.scenario.simulate_many([self.plan_of(x) for x in xs], threads=1)
        return np.array([self.record(e) for e in evals])


def run_pygmo(sc, seed, budget, algo_name, m=0.02, crossover="single"):
    import pygmo as pg

    ga, isl = sc.ga, sc.islands
    pop, n, gens = ga["population"], isl["count"], isl["interval"]
    if algo_name == "sga":
        algo = pg.algorithm(pg.sga(gen=gens, cr=ga["crossover_rate"], crossover=crossover,
                                   mutation="uniform", m=m, param_s=ga["tournament"],
                                   selection="tournament", seed=seed))
        settings = f"sga gen={gens} cr={ga['crossover_rate']} {crossover} uniform m={m} tournament={ga['tournament']}"
        prob = PlanProblem(sc)
    elif algo_name == "gaco":
        g = pg.gaco(gen=gens, ker=pop, memory=True, seed=seed)
        g.set_bfe(pg.bfe())
        algo = pg.algorithm(g)
        settings = f"gaco gen={gens} ker={pop} memory=True bfe"
        prob = BatchPlanProblem(sc)
    else:
        algo = pg.algorithm(pg.sade(gen=gens, variant=2, variant_adptv=1, seed=seed))
        settings = f"sade gen={gens} variant=2 variant_adptv=1"
        prob = PlanProblem(sc, continuous=True)
    settings += f" islands={n} pop={pop} ring migration every evolve"
    archi = pg.archipelago(n=n, t=pg.topology(pg.ring()), algo=algo, prob=pg.problem(prob),
                           pop_size=pop, udi=pg.mp_island(), seed=seed)
    evolves, reached, evaluations = 0, False, 0
    while True:
        probs = [isl_.get_population().problem for isl_ in archi]
        udps = [p.extract(type(prob)) for p in probs]
        counts = [u.count for u in udps]
        evaluations = spent = sum(counts)
        hits = [u.reached_at for u in udps if u.reached_at is not None]
        if hits:
            # The end of the generation of the first reach, all islands alike (sga and sade
            # evaluate `pop` plans a generation, after the `pop` of the first population).
            evaluations = n * pop * math.ceil(min(hits) / pop)
            reached = True
            break
        if evaluations >= budget:
            break
        archi.evolve(1)
        archi.wait_check()
        evolves += 1
    best = max((u.best for u in udps if u.best is not None), key=lambda b: b[0])
    return dict(reached=reached, evaluations=evaluations, evaluations_spent=spent,
                generations=evolves * gens, best_fitness=best[0], executed=best[1],
                distance=best[2], settings=settings)


# ---------------------------------------------------------------- selfplan itself


def run_selfplan(sc, seed, budget, in_process, binary):
    kw = {} if in_process else {"in_process": False, "binary": binary}
    r = selfplan.plan(sc, seed=seed, max_evaluations=budget, **kw)
    return dict(reached=r.reached, evaluations=r.evaluations, generations=r.generations,
                best_fitness=r.fitness, executed=r.executed, distance=r.distance,
                settings=f"{r.mode} islands={r.islands} strategies={','.join(sc.islands['strategies'])}")


def run_one(method, sc, seed, budget, threads, binary):
    t0 = time.perf_counter()
    if method == "deap":
        r = run_deap(sc, seed, budget, threads)
    elif method == "pygmo":
        r = run_pygmo(sc, seed, budget, "sga")
    elif method == "pygmo-sade":
        r = run_pygmo(sc, seed, budget, "sade")
    elif method == "pygmo-gaco":
        r = run_pygmo(sc, seed, budget, "gaco")
    else:
        r = run_selfplan(sc, seed, budget, method == "selfplan-in-process", binary)
    wall = time.perf_counter() - t0
    return {"evaluations_spent": r["evaluations"], **r, "wall_s": wall, "wall_total_s": wall}


# ---------------------------------------------------------------- statistics and the plot


def summary(rows):
    out = ["| scenario | method | reached | success rate (95% Wilson) | evaluations to success: median [95% bootstrap] | wall s to success: median [95% bootstrap] |",
           "|---|---|---|---|---|---|"]
    keys = []
    for r in rows:
        if (r["scenario"], r["method"]) not in keys:
            keys.append((r["scenario"], r["method"]))
    for scen, m in keys:
        rs = [r for r in rows if r["scenario"] == scen and r["method"] == m]
        ok = [r for r in rs if str(r["reached"]) == "True"]
        lo, hi = wilson(len(ok), len(rs))
        e = bootstrap_median([float(r["evaluations"]) for r in ok])
        w = bootstrap_median([float(r["wall_s"]) for r in ok])
        ev = f"{e[0]:,.0f} [{e[1]:,.0f}, {e[2]:,.0f}]" if ok else "-"
        wt = f"{w[0]:.2f} [{w[1]:.2f}, {w[2]:.2f}]" if ok else "-"
        out.append(f"| {scen} | {m} | {len(ok)}/{len(rs)} | {len(ok) / len(rs):.2f} [{lo:.2f}, {hi:.2f}] | {ev} | {wt} |")
    return "\n".join(out) + "\n"


COLOURS = {"deap": "#1f77b4", "pygmo": "#ff7f0e", "pygmo-sade": "#9467bd", "pygmo-gaco": "#8c564b", "selfplan": "#2ca02c",
           "selfplan-in-process": "#17becf"}


DASHED = {"selfplan-in-process": ' stroke-dasharray="6,3"'}


def ecdf_panel(svg, rs, methods, key, budget_key, x0, y0, w, h, title):
    """One ECDF (log x) of `key` over the runs that reached the goal, a line per method; the
    fraction is of all its runs, so a line ends at its success rate."""
    svg.append(f'<text x="{x0}" y="{y0 + 12}" font-weight="bold">{title}</text>')
    ok = [r for r in rs if str(r["reached"]) == "True"]
    vals = [float(r[key]) for r in ok] + [float(r[budget_key]) for r in rs]
    vals = [v for v in vals if v > 0] or [1.0]
    lo_e, hi_e = math.floor(math.log10(min(vals))), math.log10(max(vals) * 1.05)
    hi_e = max(hi_e, lo_e + 1e-6)

    def X(v):
        return x0 + w * (math.log10(max(v, 10 ** lo_e)) - lo_e) / (hi_e - lo_e)

    def Y(f):
        return y0 + 20 + h * (1 - f)

    svg.append(f'<rect x="{x0}" y="{y0 + 20}" width="{w}" height="{h}" fill="none" stroke="#333"/>')
    for d in range(lo_e, math.floor(hi_e) + 1):
        for k in (1, 2, 5):
            v = k * 10 ** d
            if v <= 10 ** hi_e:
                svg.append(f'<line x1="{X(v):.1f}" y1="{Y(0):.1f}" x2="{X(v):.1f}" y2="{Y(0) + (5 if k == 1 else 3):.1f}" stroke="#333"/>')
                label = f"{v:g}" if abs(d) < 4 else (f"1e{d}" if k == 1 else "")
                if label and (k == 1 or hi_e - lo_e < 3):
                    svg.append(f'<text x="{X(v):.1f}" y="{Y(0) + 16:.1f}" text-anchor="middle">{label}</text>')
    for f in (0.5, 1.0):
        svg.append(f'<text x="{x0 - 4}" y="{Y(f) + 4:.1f}" text-anchor="end">{f}</text>')
    for m in methods:
        mr = [r for r in rs if r["method"] == m]
        if not mr:
            continue
        xs = sorted(float(r[key]) for r in mr if str(r["reached"]) == "True")
        pts, f = [(x0, Y(0))], 0.0
        for v in xs:
            pts.append((X(v), Y(f)))
            f += 1 / len(mr)
            pts.append((X(v), Y(f)))
        pts.append((x0 + w, Y(f)))
        svg.append(f'<polyline fill="none" stroke-width="2" stroke="{COLOURS.get(m, "#000")}"{DASHED.get(m, "")} points="'
                   + " ".join(f"{a:.1f},{b:.1f}" for a, b in pts) + '"/>')


def plot_svg(rows, path):
    """Per scenario: success rate with Wilson intervals (bars), and the ECDFs of evaluations and
    of wall seconds to success (log x), one colour per method. Plain SVG: no plotting library."""
    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    methods = [m for m in METHODS if any(r["method"] == m for r in rows)]
    W, H, pad = 1180, 250, 50
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H * len(scens) + 40}" '
           f'font-family="sans-serif" font-size="11">', '<rect width="100%" height="100%" fill="white"/>']
    for i, m in enumerate(methods):
        svg.append(f'<rect x="{pad + i * 160}" y="8" width="12" height="12" fill="{COLOURS.get(m, "#000")}"/>'
                   f'<text x="{pad + i * 160 + 16}" y="18">{m}</text>')
    for si, scen in enumerate(scens):
        y0 = 40 + si * H
        rs = [r for r in rows if r["scenario"] == scen]
        bx, bw, bh = pad, 260, H - 70
        svg.append(f'<text x="{bx}" y="{y0 + 12}" font-weight="bold">{scen}: success rate (95% Wilson)</text>')
        svg.append(f'<line x1="{bx}" y1="{y0 + 20 + bh}" x2="{bx + bw}" y2="{y0 + 20 + bh}" stroke="#333"/>')
        for k, m in enumerate(methods):
            mr = [r for r in rs if r["method"] == m]
            if not mr:
                continue
            ok = sum(str(r["reached"]) == "True" for r in mr)
            p, (lo, hi) = ok / len(mr), wilson(ok, len(mr))
            x = bx + 10 + k * (bw - 20) / len(methods)
            w = (bw - 20) / len(methods) * 0.7
            svg.append(f'<rect x="{x:.1f}" y="{y0 + 20 + bh * (1 - p):.1f}" width="{w:.1f}" height="{bh * p:.1f}" '
                       f'fill="{COLOURS.get(m, "#000")}"/>')
            cx = x + w / 2
            svg.append(f'<line x1="{cx:.1f}" y1="{y0 + 20 + bh * (1 - hi):.1f}" x2="{cx:.1f}" '
                       f'y2="{y0 + 20 + bh * (1 - lo):.1f}" stroke="#000"/>')
            svg.append(f'<text x="{cx:.1f}" y="{y0 + 34 + bh}" text-anchor="middle">{ok}/{len(mr)}</text>')
        ecdf_panel(svg, rs, methods, "evaluations", "budget", pad + 320, y0, 370, bh,
                   f"{scen}: ECDF of evaluations to success")
        ecdf_panel(svg, rs, methods, "wall_s", "wall_total_s", pad + 750, y0, 370, bh,
                   f"{scen}: ECDF of wall seconds to success (2 cores)")
    svg.append("</svg>")
    Path(path).write_text("\n".join(svg) + "\n")


# ---------------------------------------------------------------- the command


def repo_binary(named):
    """`--bin`, else $SELFPLAN_BIN or `selfplan` on PATH, else this checkout's own build
    (target/release, then target/debug: `cargo build --release --bin selfplan`)."""
    try:
        return selfplan.find_binary(named)
    except selfplan.Error:
        if named:
            raise
        root = Path(__file__).resolve().parents[2]
        for build in ("release", "debug"):
            exe = root / "target" / build / "selfplan"
            if exe.is_file() and os.access(exe, os.X_OK):
                return str(exe)
        raise


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", default=",".join(METHODS), help=f"comma-separated, of {METHODS}")
    ap.add_argument("--scenario", help="comma-separated scenario files")
    ap.add_argument("--merge", help="comma-separated peers.csv files: no runs; their rows merged into "
                                    "--out's peers.csv, summary and plot")
    ap.add_argument("--seeds", type=int, default=10, help="seeds first-seed .. first-seed+K-1")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--method-seeds", default="",
                    help="METHOD=K,...: run METHOD on the first K seeds only (a slow peer on a long budget)")
    ap.add_argument("--budget", type=int, help="evaluations per run; default the scenario's max_evaluations")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="DEAP's simulate_many threads")
    ap.add_argument("--bin", help="the selfplan binary for `selfplan` (default $SELFPLAN_BIN, PATH, "
                                  "then this checkout's target/release or target/debug)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    methods = [m for m in a.method.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or a.seeds < 1:
        ap.error(f"--method {unknown}: not of {METHODS}" if unknown else "--seeds: at least 1")
    few = {}
    for item in filter(None, a.method_seeds.split(",")):
        m, _, k = item.partition("=")
        if m not in METHODS or not k.isdigit():
            ap.error(f"--method-seeds {item!r}: give METHOD=K, METHOD of {METHODS}")
        few[m] = int(k)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.merge:
        rows = [row for p in a.merge.split(",") if p for row in csv.DictReader(open(p))]
        # Scenario by scenario, in the order given; a method's rows by seed.
        order = {m: i for i, m in enumerate(METHODS)}
        scen = list(dict.fromkeys(r["scenario"] for r in rows))
        rows.sort(key=lambda r: (scen.index(r["scenario"]), int(r["seed"]), order.get(r["method"], 99)))
        with open(out / "peers.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS)
            w.writeheader()
            w.writerows({k: r.get(k, "") for k in COLUMNS} for r in rows)
        (out / "peers.md").write_text(summary(rows))
        plot_svg(rows, out / "peers.svg")
        print(summary(rows))
        return
    if not a.scenario:
        ap.error("--scenario: give the scenario files to run (or --merge CSV files)")
    scenarios = [selfplan.Scenario.load(p) for p in a.scenario.split(",") if p]
    binary = repo_binary(a.bin) if any(m == "selfplan" for m in methods) else None
    if any(m.startswith("pygmo") for m in methods):
        import pygmo as pg
        pg.mp_island.init_pool(os.cpu_count())  # started once, outside every run's time
    rows = []
    path = out / "peers.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for sc in scenarios:
            budget = a.budget or sc.stop["max_evaluations"] or 320_000
            for seed in range(a.first_seed, a.first_seed + a.seeds):
                for m in methods:
                    if seed >= a.first_seed + few.get(m, a.seeds):
                        continue
                    r = run_one(m, sc, seed, budget, a.threads, binary)
                    row = {"scenario": sc.name, "method": m, "seed": seed, "budget": budget, **r}
                    row = {k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items() if k in COLUMNS}
                    w.writerow(row)
                    f.flush()
                    rows.append(row)
                    print(f"{sc.name} seed {seed} {m}: reached {row['reached']}, {row['evaluations']} evaluations, "
                          f"{row['wall_s']} s", flush=True)
    (out / "peers.md").write_text(summary(rows))
    plot_svg(rows, out / "peers.svg")
    print(summary(rows))
    print(f"wrote {path}, {out / 'peers.md'}, {out / 'peers.svg'}")
    if any(m.startswith("pygmo") for m in methods):
        pg.mp_island.shutdown_pool()


if __name__ == "__main__":
    main()
