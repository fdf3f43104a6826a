"""Session fixtures of the assistance tests: the shipped activity map, the real bundled
embedding model, and a tiny randomly initialised NLI model saved to a temp dir."""

from __future__ import annotations

import pytest

from tmm_prob.assist.activities import load_activity_map


@pytest.fixture(scope="session")
def activity_map():
    return load_activity_map()


@pytest.fixture(scope="session")
def embedding_reasoner(activity_map):
    from tmm_prob.assist.embedding import EmbeddingReasoner

    return EmbeddingReasoner(activity_map=activity_map)


@pytest.fixture(scope="session")
def tiny_nli_dir(tmp_path_factory):
    """A 1-layer BERT sequence classifier with NLI labels and the bundled MiniLM tokenizer."""
    torch = pytest.importorskip("torch")
    from transformers import AutoTokenizer, BertConfig, BertForSequenceClassification

    from tmm_prob.assist.embedding import bundled_model_path

    d = tmp_path_factory.mktemp("tiny_nli")
    tok = AutoTokenizer.from_pretrained(str(bundled_model_path()))
    cfg = BertConfig(
        vocab_size=tok.vocab_size,
        hidden_size=16,
        num_hidden_layers=1,
        num_attention_heads=2,
        intermediate_size=32,
        max_position_embeddings=128,
        id2label={0: "entailment", 1: "neutral", 2: "contradiction"},
        label2id={"entailment": 0, "neutral": 1, "contradiction": 2},
    )
    torch.manual_seed(0)
    model = BertForSequenceClassification(cfg)
    # Spread the classifier's outputs so scores differ visibly between hypotheses.
    with torch.no_grad():
        model.classifier.weight.mul_(50.0)
    model.save_pretrained(d)
    tok.save_pretrained(d)
    return d
