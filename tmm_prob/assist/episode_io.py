"""Reading the belief checkpoints an episode run saved (file I/O kept out of the reasoning code).

Layout of a run directory (written with :func:`tmm_prob.belief.save_belief`)::

    RUN/beliefs/final_robot.json
    RUN/beliefs/final_human_inferred.json
    RUN/beliefs/checkpoint_<k>_robot.json           k = 0, 1, ...
    RUN/beliefs/checkpoint_<k>_human_inferred.json

``RUN`` may also be the ``beliefs`` directory itself.  A run folder written by tmm_prob (a result or a
report) is read through its manifest: an incomplete folder is refused, and only the belief files the
manifest lists are read (so checkpoints left by an older run in the same folder are never mixed in).
A bare ``beliefs`` folder assembled by hand (no manifest anywhere) is read as it is.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..belief import BeliefState, load_belief
from ..errors import FormatError

__all__ = ["beliefs_dir", "load_final_pair", "load_checkpoint_pairs"]



def beliefs_dir(run: str | Path) -> Path:
    """The directory holding the belief files of ``run`` (``run/beliefs`` or ``run``)."""
    run = Path(run)
    if not run.exists():
        raise FileNotFoundError(2, "No such file or directory", str(run))
    if not run.is_dir():
        raise FormatError(f"{run} is not a directory (expected a RUN folder written by `tmm-prob run` or `compare`)")
    sub = run / "beliefs"
    return sub if sub.is_dir() else run


def _listed(run: str | Path, d: Path) -> set[str] | None:
    """Names of the belief files the run's manifest lists (None: a hand-assembled beliefs folder)."""
    from ..io import MANIFEST_NAME, read_manifest

    run = Path(run)
    root = run if d != run else run.parent  # the run folder, or the parent of a beliefs folder given directly
    if (root / MANIFEST_NAME).is_file() or (root / "config.json").is_file():
        files = read_manifest(root, ("result", "report", "stream"))["files"]
        return {Path(f).name for f in files if f.startswith("beliefs/")}
    return None


def _variant_tag(d: Path, listed: set[str] | None) -> str:
    """The file-name tag of the run's variant: none for the default factor-graph variant, else the one
    other variant's tag when the run holds exactly one (``tmm-prob run --estimator deterministic``)."""
    names = listed if listed is not None else {p.name for p in d.iterdir()}
    if "final_robot.json" in names:
        return ""
    tags = sorted(n[len("final_robot"):-len(".json")] for n in names
                  if n.startswith("final_robot__") and n.endswith(".json"))
    if len(tags) == 1:
        return tags[0]
    if not tags:
        raise FormatError(f"{d} has no final_robot*.json (expected the beliefs of a RUN folder)")
    raise FormatError(f"{d} holds several variants ({', '.join(t.lstrip('_') for t in tags)}): "
                      "give a RUN folder of one variant")


def load_final_pair(run: str | Path) -> tuple[BeliefState, BeliefState]:
    """``(β_robot, β̂_human)`` at the end of the episode (of the run's one variant)."""
    d = beliefs_dir(run)
    listed = _listed(run, d)
    tag = _variant_tag(d, listed)
    robot, human = d / f"final_robot{tag}.json", d / f"final_human_inferred{tag}.json"
    for f in (robot, human):
        if not f.is_file() or (listed is not None and f.name not in listed):
            raise FormatError(f"{d} has no {f.name} (expected final_robot and final_human_inferred beliefs)")
    return load_belief(robot), load_belief(human)


def load_checkpoint_pairs(run: str | Path) -> list[tuple[int, BeliefState, BeliefState]]:
    """Every saved checkpoint as ``(k, β_robot, β̂_human)``, in order of ``k``."""
    d = beliefs_dir(run)
    listed = _listed(run, d)
    tag = _variant_tag(d, listed)
    pattern = re.compile(rf"^checkpoint_(\d+)_robot{re.escape(tag)}\.json$")
    out = []
    for f in d.iterdir():
        m = pattern.match(f.name)
        if not m or (listed is not None and f.name not in listed):
            continue
        k = int(m.group(1))
        human = d / f"checkpoint_{k}_human_inferred{tag}.json"
        if not human.is_file():
            raise FormatError(f"{d} has {f.name} but no {human.name}")
        out.append((k, load_belief(f), load_belief(human)))
    if not out:
        raise FormatError(f"{d} holds no checkpoint_<k>_robot.json files")
    return sorted(out, key=lambda r: r[0])
