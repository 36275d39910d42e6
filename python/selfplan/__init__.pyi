from ._plan import PlanResult as PlanResult, find_binary as find_binary, plan as plan
from ._selfplan import Error as Error, Evaluation as Evaluation, Scenario as Scenario

__all__ = ["Error", "Evaluation", "PlanResult", "Scenario", "find_binary", "plan"]
