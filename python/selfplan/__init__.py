"""selfplan from Python: scenarios, the quasi-static simulator and the planner.

    import selfplan
    s = selfplan.Scenario.load("scenarios/step-5in.toml")
    e = s.simulate([1, 1, 301, 401])        # an Evaluation: executed, fitness, reached, ...
    many = s.simulate_many(plans)            # threads, the GIL released, results in order
    lines = s.trace(plan)                    # the lines `selfplan verify --trace` writes
    r = selfplan.plan(s, seed=3)             # the island search: a PlanResult (the plan file)
    r = selfplan.plan(s, seed=3, in_process=False)   # on processes, as `selfplan plan` runs it

Errors are `selfplan.Error` (a ValueError) with the message the command line gives.
"""
from ._plan import PlanResult, find_binary, plan
from ._selfplan import Error, Evaluation, Scenario

__all__ = ["Error", "Evaluation", "PlanResult", "Scenario", "find_binary", "plan"]
