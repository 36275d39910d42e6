"""Type stubs of selfplan's native module (python/src/lib.rs)."""
from os import PathLike
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

class Error(ValueError):
    """A scenario, plan or option selfplan refuses; the message is the command line's."""

class Evaluation:
    """One plan's figures, as `selfplan verify` prints them."""
    executed: int
    fitness: float
    reached: bool
    energy: float
    """Joules."""
    distance: float
    """Metres to the goal."""
    stop: Optional[str]
    """The violated constraint (`static_stability`, ...), or None."""
    stop_detail: Optional[str]
    stop_module: Optional[int]
    """The 1-based module the plan stopped at, or None."""

class Scenario:
    """A scenario ready to simulate; picklable (as its text and path: its files are read again)."""
    @staticmethod
    def load(path: str | PathLike[str]) -> Scenario: ...
    @staticmethod
    def from_toml(text: str, base_dir: str | PathLike[str] = ..., name: str = ...) -> Scenario: ...
    @property
    def name(self) -> str: ...
    @property
    def path(self) -> Path:
        """The file the scenario was read from (or read as)."""
    @property
    def text(self) -> str:
        """The scenario's TOML text."""
    @property
    def sha256(self) -> str: ...
    @property
    def max_length(self) -> int: ...
    @property
    def ga(self) -> dict[str, Any]:
        """The `[ga]` settings: population, tournament, crossover_rate, mutation_rate, ..."""
    @property
    def stop(self) -> dict[str, Any]:
        """The `[stop]` rules: max_evaluations, max_generations, stop_on_goal, ..."""
    @property
    def islands(self) -> dict[str, Any]:
        """The `[islands]`: count, topology, interval, migrants, strategies."""
    @property
    def inventory(self) -> list[tuple[int, str]]:
        """The reduced inventory: (id, name) of every module the filters leave."""
    def filters(self) -> list[dict[str, Any]]:
        """Every removed module: `id`, `name`, `level` (`task`, `robot`, `physics`), `filter`, `reason`."""
    def simulate(self, plan: Sequence[int]) -> Evaluation: ...
    def simulate_many(self, plans: Sequence[Sequence[int]], threads: Optional[int] = None) -> list[Evaluation]:
        """On `threads` threads with the GIL released; results in the plans' order."""
    def trace(self, plan: Sequence[int]) -> list[dict[str, Any]]:
        """The lines `selfplan verify --trace` writes."""

def _plan_in_process(
    scenario: Scenario,
    seed: int = 1,
    islands: Optional[int] = None,
    threads: Optional[int] = None,
    max_evaluations: Optional[int] = None,
    progress: Optional[Callable[[dict[str, Any]], Any]] = None,
) -> str:
    """The search in this process; the plan file as JSON text (`selfplan.plan` wraps it)."""
