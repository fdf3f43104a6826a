"""Active assistance: what the person is unaware of (O_unaware), and which of it matters for an activity.

Importing this package is light: sentence-transformers, transformers and
torch are imported only when a model-based reasoner first scores.
"""

from __future__ import annotations

from .activities import ActivityMap, load_activity_map
from .assistance import REASONER_NAMES, Advice, advise, make_reasoner
from .embedding import EmbeddingParams, EmbeddingReasoner, bundled_model_path
from .episode_io import beliefs_dir, load_checkpoint_pairs, load_final_pair
from .evaluation import (
    EvaluationResult,
    Query,
    Scores,
    SyntheticParams,
    checkpoint_indices,
    evaluate,
    fit_threshold,
    precision_recall_f1,
    queries_from_checkpoints,
    synthetic_checkpoints,
    synthetic_queries,
)
from .nli import DEFAULT_NLI_MODEL, NLIParams, NLIReasoner
from .ollama import OllamaClient, OllamaParams, OllamaReasoner
from .prompts import PROMPT_STYLES, build_prompt, parse_bool_reply, parse_list_reply
from .reasoners import BaseReasoner, RandomReasoner, Reasoner, ReasonerError, Selection
from .report import comparison_table, per_activity_table
from .unaware import UnawareObject, UnawareParams, probability_belief_wrong, unaware_objects

__all__ = [
    "ActivityMap",
    "load_activity_map",
    "UnawareParams",
    "UnawareObject",
    "unaware_objects",
    "probability_belief_wrong",
    "Reasoner",
    "BaseReasoner",
    "ReasonerError",
    "Selection",
    "RandomReasoner",
    "EmbeddingParams",
    "EmbeddingReasoner",
    "bundled_model_path",
    "NLIParams",
    "NLIReasoner",
    "DEFAULT_NLI_MODEL",
    "OllamaParams",
    "OllamaReasoner",
    "OllamaClient",
    "PROMPT_STYLES",
    "build_prompt",
    "parse_list_reply",
    "parse_bool_reply",
    "Query",
    "Scores",
    "EvaluationResult",
    "SyntheticParams",
    "precision_recall_f1",
    "checkpoint_indices",
    "queries_from_checkpoints",
    "synthetic_checkpoints",
    "synthetic_queries",
    "fit_threshold",
    "evaluate",
    "Advice",
    "advise",
    "make_reasoner",
    "REASONER_NAMES",
    "beliefs_dir",
    "load_final_pair",
    "load_checkpoint_pairs",
    "comparison_table",
    "per_activity_table",
]
