"""Relevance by zero-shot natural-language inference (the paper's deBERTa-v3 row).

The premise is an activity sentence, each object is a candidate label posed
as a hypothesis ("A {object} is needed for this."), and the ``transformers``
``zero-shot-classification`` pipeline returns, with ``multi_label=True``, the
entailment-versus-contradiction probability of each hypothesis independently.
That probability is the score.

The model is given by id or local path (default: the paper's
``MoritzLaurer/DeBERTa-v3-large-mnli-fever-anli-ling-wanli``); its config must
name an ``entailment`` label.  Weights are never fetched here unless the
Hugging Face hub is reachable and allowed; with ``HF_HUB_OFFLINE=1`` a model
that is not in the local cache raises :class:`ReasonerError`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from .activities import ActivityMap
from .reasoners import BaseReasoner, ReasonerError

__all__ = ["NLIParams", "NLIReasoner", "DEFAULT_NLI_MODEL"]

log = logging.getLogger(__name__)

#: The model of the paper's zero-shot row.
DEFAULT_NLI_MODEL = "MoritzLaurer/DeBERTa-v3-large-mnli-fever-anli-ling-wanli"


@dataclass(frozen=True)
class NLIParams:
    """Parameters of :class:`NLIReasoner`.

    Attributes
    ----------
    model : str
        Hugging Face model id or a local directory.
    premise_template : str
        Contains ``{activity}``.
    hypothesis_template : str
        Contains ``{}`` (the pipeline's placeholder for the object's spoken name).
    threshold : float
        Decision threshold on the entailment probability (0.5: "more likely entailed than contradicted").
    device : int or str
        Pipeline device (-1 / "cpu" for CPU).
    batch_size : int
    """

    model: str = DEFAULT_NLI_MODEL
    premise_template: str = "Someone is {activity}."
    hypothesis_template: str = "A {} is needed for this."
    threshold: float = 0.5
    device: int | str = -1
    batch_size: int = 8

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or not self.model:
            raise ValidationError(f"model must be a non-empty model id or path, got {self.model!r}")
        if "{activity}" not in self.premise_template:
            raise ValidationError(f"premise_template must contain {{activity}}, got {self.premise_template!r}")
        if "{}" not in self.hypothesis_template:
            raise ValidationError(f"hypothesis_template must contain {{}}, got {self.hypothesis_template!r}")


class NLIReasoner(BaseReasoner):
    """Zero-shot NLI relevance with a ``transformers`` pipeline."""

    name = "nli"

    def __init__(self, params: NLIParams | None = None, activity_map: ActivityMap | None = None) -> None:
        self.params = NLIParams() if params is None else params
        super().__init__(self.params.threshold, activity_map)
        self._pipe = None
        self._cache: dict[tuple[str, str], float] = {}

    def _load(self):
        if self._pipe is None:
            from transformers import pipeline

            log.info("loading zero-shot NLI model %s", self.params.model)
            try:
                self._pipe = pipeline(
                    "zero-shot-classification", model=self.params.model, device=self.params.device
                )
            except (OSError, ValueError, ImportError) as exc:
                raise ReasonerError(
                    f"cannot load the NLI model {self.params.model!r}: {exc}. "
                    "Give a local model directory or a model id present in the Hugging Face cache "
                    "(downloads are disabled when HF_HUB_OFFLINE=1)."
                ) from exc
            label2id = {k.lower(): v for k, v in self._pipe.model.config.label2id.items()}
            if not any(k.startswith("entail") for k in label2id):
                raise ReasonerError(
                    f"the model {self.params.model!r} is not an NLI model: its label2id {label2id} names no "
                    "'entailment' label"
                )
        return self._pipe

    def score(self, activity: str, objects: Sequence[str]) -> np.ndarray:
        """Entailment probabilities, shape (n,), of "a <object> is needed" given the activity."""
        uniq = [c for c in dict.fromkeys(objects) if (activity, c) not in self._cache]
        if uniq:
            pipe = self._load()
            names = [self.display(c) for c in uniq]
            out = pipe(
                self.params.premise_template.format(activity=activity),
                candidate_labels=names,
                hypothesis_template=self.params.hypothesis_template,
                multi_label=True,
                batch_size=self.params.batch_size,
            )
            by_name = dict(zip(out["labels"], out["scores"]))
            for c, n in zip(uniq, names):
                self._cache[(activity, c)] = float(by_name[n])
        return np.array([self._cache[(activity, c)] for c in objects])
