"""`selfplan.plan`: the island search, in this process or on processes as `selfplan plan` runs it.

In process (the default) the coordinator's library runs the islands on threads with the GIL
released. With ``in_process=False`` the search is ``selfplan plan``'s own: the ``selfplan`` binary
(``binary=``, else ``$SELFPLAN_BIN``, else ``selfplan`` on ``PATH``) starts its island and
sim-worker processes, its ``--progress -`` events come to ``progress`` as they are written, and
its plan file is read back. Either way the result is the plan file, verified by a simulation
from the start; the same seed gives the same plan in both (the determinism contract).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from dataclasses import dataclass, field
from hashlib import sha256
from pathlib import Path
from typing import Any, Callable, Optional, Union

from ._selfplan import Error, Scenario, _plan_in_process

__all__ = ["PlanResult", "plan"]


@dataclass(frozen=True)
class PlanResult:
    """A search's plan file: its figures as attributes, the whole file as ``file``."""

    plan: list[int]
    """The module ids of the plan (what the search found, after any executed prefix)."""
    reached: bool
    verified: bool
    """The figures were confirmed by a simulation of the whole plan from the start."""
    fitness: float
    executed: int
    energy: float
    """Joules."""
    distance: float
    """Metres to the goal."""
    evaluations: int
    """Plans evaluated, all islands together, until the search stopped (at the goal, when
    ``stop_on_goal``)."""
    generations: int
    wall_seconds: float
    seed: int
    islands: int
    mode: str
    stop_reason: str
    stop: Optional[dict[str, Any]]
    file: dict[str, Any] = field(repr=False)

    @staticmethod
    def of_file(file: dict[str, Any]) -> "PlanResult":
        """The result of a plan file's JSON (as ``selfplan plan --out`` writes it)."""
        keys = ("plan", "reached", "verified", "fitness", "executed", "energy", "distance",
                "evaluations", "generations", "wall_seconds", "seed", "islands", "mode",
                "stop_reason", "stop")
        return PlanResult(**{k: file.get(k) for k in keys}, file=file)

    def save(self, path: Union[str, os.PathLike]) -> None:
        """Writes the plan file (what ``selfplan verify``, ``view`` and ``replan`` read)."""
        Path(path).write_text(json.dumps(self.file, indent=2) + "\n")


def plan(
    scenario: Union[Scenario, str, os.PathLike],
    seed: int = 1,
    islands: Optional[int] = None,
    in_process: bool = True,
    max_evaluations: Optional[int] = None,
    progress: Optional[Callable[[dict[str, Any]], Any]] = None,
    threads: Optional[int] = None,
    workers: Optional[int] = None,
    binary: Optional[Union[str, os.PathLike]] = None,
) -> PlanResult:
    """Plans ``scenario`` (a ``Scenario`` or a scenario file's path) with ``seed``.

    ``islands``: default the scenario's ``[islands] count``. ``max_evaluations``: the budget in
    place of the scenario's ``[stop] max_evaluations``. ``progress``: called with each
    ``--progress`` event (a dict: ``start``, ``progress``, ``migration``, ``fault``, ``end``).
    ``threads`` (in process) and ``workers`` (processes) as ``--threads`` and ``--workers``.
    Raises ``selfplan.Error`` with the CLI's message for what selfplan refuses.
    """
    if not isinstance(scenario, Scenario):
        scenario = Scenario.load(scenario)
    if in_process:
        if workers is not None or binary is not None:
            raise Error("workers and binary are for in_process=False (sim-worker processes)")
        text = _plan_in_process(scenario, seed, islands, threads, max_evaluations, progress)
        return PlanResult.of_file(json.loads(text))
    if threads is not None:
        raise Error("threads is for in_process=True (processes use workers)")
    return _plan_processes(scenario, seed, islands, max_evaluations, progress, workers, binary)


def find_binary(binary: Optional[Union[str, os.PathLike]] = None) -> str:
    """The ``selfplan`` binary: ``binary``, else ``$SELFPLAN_BIN``, else ``selfplan`` on PATH."""
    named = binary or os.environ.get("SELFPLAN_BIN")
    if named:
        if not (os.path.isfile(named) and os.access(named, os.X_OK)):
            raise Error(f"{named}: not an executable selfplan binary")
        return str(named)
    found = shutil.which("selfplan")
    if found is None:
        raise Error(
            "in_process=False runs the selfplan binary, and none was found: give binary=, set "
            "SELFPLAN_BIN, or put selfplan on PATH (cargo install --path coordinator)"
        )
    return found


def _scenario_file(scenario: Scenario) -> tuple[Path, bool]:
    """A file holding the scenario's text beside its robot files: its own path when that file is
    the same text, else a temporary file in the same directory (``True``: remove it after)."""
    path = Path(scenario.path)
    try:
        if sha256(path.read_bytes()).hexdigest() == scenario.sha256:
            return path, False
    except OSError:
        pass
    fd, name = tempfile.mkstemp(prefix=".selfplan-", suffix=".toml", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(scenario.text)
    return Path(name), True


def _plan_processes(scenario, seed, islands, max_evaluations, progress, workers, binary):
    exe = find_binary(binary)
    path, temporary = _scenario_file(scenario)
    out_dir = tempfile.mkdtemp(prefix="selfplan-plan-")
    out = Path(out_dir) / "plan.json"
    args = [exe, "plan", str(path), "--seed", str(seed), "--out", str(out), "--progress", "-",
            "--quiet"]
    for flag, value in (("--islands", islands), ("--max-evaluations", max_evaluations),
                        ("--workers", workers)):
        if value is not None:
            args += [flag, str(value)]
    try:
        child = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        err: list[str] = []
        drain = threading.Thread(target=lambda: err.extend(child.stderr), daemon=True)
        drain.start()
        failure = None
        try:
            for line in child.stdout:
                if progress is not None and failure is None and line.strip():
                    try:
                        progress(json.loads(line))
                    except BaseException as e:  # the callable's own: stop the search, raise it
                        failure = e
                        child.send_signal(signal.SIGINT)
            child.wait()
        except BaseException:  # KeyboardInterrupt: the search stops at its next generation
            child.send_signal(signal.SIGINT)
            child.wait()
            raise
        finally:
            drain.join(timeout=10)
        if failure is not None:
            raise failure
        # Exit codes (README): 0 reached, 1 searched but not reached, 2 bad input, else a failure.
        if child.returncode not in (0, 1) or not out.exists():
            message = _cli_message(err) or f"selfplan plan exited with {child.returncode}"
            raise Error(message)
        return PlanResult.of_file(json.loads(out.read_text()))
    finally:
        if temporary:
            path.unlink(missing_ok=True)
        shutil.rmtree(out_dir, ignore_errors=True)


def _cli_message(err: list[str]) -> str:
    """The error the CLI printed (``selfplan: error: ...``), without its prefix."""
    text = "".join(err).strip()
    marker = "selfplan: error: "
    at = text.rfind(marker)
    return text[at + len(marker):] if at >= 0 else text
