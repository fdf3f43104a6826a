"""One assistance step: from ``(β_robot, β̂_human)`` and an activity to what the robot should tell the person."""

from __future__ import annotations

from dataclasses import dataclass

from ..belief import BeliefState
from ..errors import InputTypeError
from .reasoners import BaseReasoner, Selection
from .unaware import UnawareObject, UnawareParams, unaware_objects

__all__ = ["Advice", "advise", "make_reasoner", "REASONER_NAMES"]


@dataclass(frozen=True)
class Advice:
    """What to tell the person.

    Attributes
    ----------
    activity : str
    unaware : list of UnawareObject
        Every object the person is unaware of.
    selection : Selection
        The reasoner's answer on the classes of ``unaware`` (same order).
    """

    activity: str
    unaware: list[UnawareObject]
    selection: Selection

    @property
    def to_tell(self) -> list[tuple[UnawareObject, float]]:
        """The chosen unaware objects with their scores, highest first."""
        rows = [(u, float(s)) for u, s, m in zip(self.unaware, self.selection.scores, self.selection.mask) if m]
        return sorted(rows, key=lambda r: -r[1])

    def to_dict(self) -> dict:
        return {
            "activity": self.activity,
            "unaware": [
                {
                    "id": u.id,
                    "cls": u.cls,
                    "location_m": u.location.tolist(),
                    "nearest_believed_m": u.nearest_believed_m,
                    "p_wrong": u.p_wrong,
                    "score": float(s),
                    "tell": bool(m),
                }
                for u, s, m in zip(self.unaware, self.selection.scores, self.selection.mask)
            ],
        }


def advise(
    robot: BeliefState,
    human: BeliefState,
    activity: str,
    reasoner: BaseReasoner,
    params: UnawareParams | None = None,
) -> Advice:
    """O_unaware of ``(robot, human)`` filtered by ``reasoner`` for ``activity``."""
    if not isinstance(reasoner, BaseReasoner):
        raise InputTypeError(f"reasoner must be a BaseReasoner, got {type(reasoner).__name__}")
    unaware = unaware_objects(robot, human, params)
    selection = reasoner.select(activity, [u.cls for u in unaware])
    return Advice(selection.activity, unaware, selection)


#: Names accepted by :func:`make_reasoner`.
REASONER_NAMES = ("embedding", "nli", "ollama", "random")


def make_reasoner(
    name: str,
    *,
    threshold: float | None = None,
    model: str | None = None,
    style: str = "list_cot",
    url: str | None = None,
    timeout_s: float | None = None,
    seed: int = 0,
    activity_map=None,
) -> BaseReasoner:
    """A reasoner by name (``embedding``, ``nli``, ``ollama`` or ``random``) with the usual options.

    ``model`` is the sentence-transformers directory (embedding), the model id
    or path (nli) or the Ollama tag (ollama); ``None`` keeps each default.
    """
    from dataclasses import replace

    from ..errors import ValidationError
    from .embedding import EmbeddingParams, EmbeddingReasoner
    from .nli import NLIParams, NLIReasoner
    from .ollama import OllamaParams, OllamaReasoner
    from .reasoners import RandomReasoner

    if name == "embedding":
        p = EmbeddingParams()
        p = replace(p, threshold=p.threshold if threshold is None else float(threshold), model_path=model)
        return EmbeddingReasoner(p, activity_map)
    if name == "nli":
        p = NLIParams()
        p = replace(p, threshold=p.threshold if threshold is None else float(threshold), model=model or p.model)
        return NLIReasoner(p, activity_map)
    if name == "ollama":
        p = OllamaParams()
        p = replace(p, model=model or p.model, style=style, url=url or p.url, timeout_s=timeout_s or p.timeout_s,
                    seed=seed)
        return OllamaReasoner(p, activity_map)
    if name == "random":
        return RandomReasoner(p=0.5, seed=seed, activity_map=activity_map)
    raise ValidationError(f"reasoner must be one of {REASONER_NAMES}, got {name!r}")
