"""The embedding reasoner on the real bundled all-MiniLM-L6-v2, the NLI reasoner through the real
transformers zero-shot pipeline on a tiny random model (weights of the paper's model can't be fetched)."""

import numpy as np
import pytest

from tmm_prob.assist.embedding import EmbeddingParams, EmbeddingReasoner, bundled_model_path
from tmm_prob.assist.nli import NLIParams, NLIReasoner
from tmm_prob.assist.reasoners import ReasonerError, Selection
from tmm_prob.errors import InputTypeError, ValidationError


def test_bundled_model_found_offline():
    path = bundled_model_path()
    assert (path / "model.safetensors").is_file() and (path / "modules.json").is_file()


def test_embedding_ranks_obvious_objects_first(embedding_reasoner):
    sel = embedding_reasoner.select("brushing teeth", ["toothbrush", "fryingpan", "toothpaste", "remotecontrol"])
    assert isinstance(sel, Selection)
    ranked = [c for c, _, _ in sel.ranked()]
    assert set(ranked[:2]) == {"toothbrush", "toothpaste"}
    assert {c for c, _ in sel.chosen} >= {"toothbrush", "toothpaste"}
    assert "remotecontrol" not in {c for c, _ in sel.chosen}
    s = embedding_reasoner.select("watching television", ["remotecontrol", "washingsponge"])
    assert s.scores[0] > s.scores[1]


def test_embedding_scores_are_per_object_and_order_invariant(embedding_reasoner):
    objs = ["plate", "mug", "plate", "book"]
    a = embedding_reasoner.score("washing the dishes", objs)
    b = embedding_reasoner.score("washing the dishes", objs[::-1])
    np.testing.assert_allclose(a, b[::-1], atol=1e-6)
    assert a[0] == pytest.approx(a[2])
    assert np.all((a > -1) & (a < 1))
    empty = embedding_reasoner.select("washing the dishes", [])
    assert empty.objects == () and empty.chosen == []


def test_embedding_query_relative_and_validation(embedding_reasoner, activity_map):
    rel = EmbeddingReasoner(EmbeddingParams(query_relative=1.0), activity_map)
    rel._model = embedding_reasoner._load()  # share the loaded model, not its cache
    objs = ["plate", "mug", "book"]
    np.testing.assert_allclose(rel.score("reading a book", objs),
                               embedding_reasoner.score("reading a book", objs)
                               - embedding_reasoner.score("reading a book", objs).mean(), atol=1e-6)
    with pytest.raises(ValidationError, match="object_templates must each contain"):
        EmbeddingParams(object_templates=("no placeholder",))
    with pytest.raises(InputTypeError, match="activity must be a non-empty string"):
        embedding_reasoner.select("", ["mug"])
    with pytest.raises(InputTypeError, match="single string"):
        embedding_reasoner.select("reading a book", "book")


def test_nli_through_the_real_pipeline_matches_a_manual_forward_pass(tiny_nli_dir, activity_map):
    import torch
    from transformers import AutoModelForSequenceClassification, AutoTokenizer

    r = NLIReasoner(NLIParams(model=str(tiny_nli_dir)), activity_map)
    objs = ["plate", "remotecontrol", "plate", "dishbowl"]
    sel = r.select("washing the dishes", objs)
    assert sel.scores.shape == (4,) and np.all((sel.scores > 0) & (sel.scores < 1))
    assert sel.scores[0] == sel.scores[2]
    # Reference: entailment vs contradiction softmax for each premise/hypothesis pair (multi_label).
    tok = AutoTokenizer.from_pretrained(tiny_nli_dir)
    model = AutoModelForSequenceClassification.from_pretrained(tiny_nli_dir).eval()
    for c, s in zip(objs, sel.scores):
        enc = tok("Someone is washing the dishes.", f"A {activity_map.name(c)} is needed for this.",
                  return_tensors="pt")
        with torch.no_grad():
            logits = model(**enc).logits[0]
        expected = torch.softmax(logits[[0, 2]], dim=0)[0].item()
        assert s == pytest.approx(expected, abs=1e-4)
    assert len(set(np.round(sel.scores, 6))) > 1


def test_nli_clear_errors(tmp_path, tiny_nli_dir, activity_map):
    with pytest.raises(ReasonerError, match="cannot load the NLI model"):
        NLIReasoner(NLIParams(model=str(tmp_path / "nothing_here")), activity_map).score("reading a book", ["book"])
    # A classifier without an entailment label is refused by name.
    from transformers import AutoModelForSequenceClassification, AutoTokenizer

    m = AutoModelForSequenceClassification.from_pretrained(tiny_nli_dir)
    m.config.id2label = {0: "pos", 1: "neu", 2: "neg"}
    m.config.label2id = {"pos": 0, "neu": 1, "neg": 2}
    d = tmp_path / "not_nli"
    m.save_pretrained(d)
    AutoTokenizer.from_pretrained(tiny_nli_dir).save_pretrained(d)
    with pytest.raises(ReasonerError, match="entailment"):
        NLIReasoner(NLIParams(model=str(d)), activity_map).score("reading a book", ["book"])
