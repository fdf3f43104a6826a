"""Reading the belief checkpoints an episode run saved (file I/O kept out of the reasoning code).

Layout of a run directory (written with :func:`tmm_prob.belief.save_belief`)::

    RUN/beliefs/final_robot.json
    RUN/beliefs/final_human_inferred.json
    RUN/beliefs/checkpoint_<k>_robot.json           k = 0, 1, ...
    RUN/beliefs/checkpoint_<k>_human_inferred.json

``RUN`` may also be the ``beliefs`` directory itself.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..belief import BeliefState, load_belief
from ..errors import FormatError

__all__ = ["beliefs_dir", "load_final_pair", "load_checkpoint_pairs"]

_CHECKPOINT = re.compile(r"^checkpoint_(\d+)_robot\.json$")


def beliefs_dir(run: str | Path) -> Path:
    """The directory holding the belief files of ``run`` (``run/beliefs`` or ``run``)."""
    run = Path(run)
    if not run.exists():
        raise FileNotFoundError(2, "No such file or directory", str(run))
    if not run.is_dir():
        raise FormatError(f"{run} is not a directory (expected an episode run directory)")
    sub = run / "beliefs"
    return sub if sub.is_dir() else run


def load_final_pair(run: str | Path) -> tuple[BeliefState, BeliefState]:
    """``(β_robot, β̂_human)`` at the end of the episode."""
    d = beliefs_dir(run)
    robot, human = d / "final_robot.json", d / "final_human_inferred.json"
    for f in (robot, human):
        if not f.is_file():
            raise FormatError(f"{d} has no {f.name} (expected final_robot.json and final_human_inferred.json)")
    return load_belief(robot), load_belief(human)


def load_checkpoint_pairs(run: str | Path) -> list[tuple[int, BeliefState, BeliefState]]:
    """Every saved checkpoint as ``(k, β_robot, β̂_human)``, in order of ``k``."""
    d = beliefs_dir(run)
    out = []
    for f in d.iterdir():
        m = _CHECKPOINT.match(f.name)
        if not m:
            continue
        k = int(m.group(1))
        human = d / f"checkpoint_{k}_human_inferred.json"
        if not human.is_file():
            raise FormatError(f"{d} has {f.name} but no {human.name}")
        out.append((k, load_belief(f), load_belief(human)))
    if not out:
        raise FormatError(f"{d} holds no checkpoint_<k>_robot.json files")
    return sorted(out, key=lambda r: r[0])
