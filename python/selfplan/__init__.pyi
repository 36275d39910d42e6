from ._selfplan import Error as Error, Evaluation as Evaluation, Scenario as Scenario

__all__ = ["Error", "Evaluation", "Scenario"]
