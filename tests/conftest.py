"""Shared test factories (scikit-learn style: small, seeded, explicit)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from tmm_prob.belief import BeliefState, ObjectBelief

# Models and hubs are never reached from the tests.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


def make_belief(
    classes: list[str],
    positions: np.ndarray | None = None,
    covs: np.ndarray | float | None = None,
    rng: np.random.Generator | None = None,
    t: float | None = None,
) -> BeliefState:
    """A belief with one object per entry of ``classes`` (ids ``<cls>_<k>``).

    Positions are drawn uniformly in a 10 m x 8 m x 1.5 m box when not given;
    ``covs`` is either an (N, 3, 3) array or an isotropic standard deviation (metres).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    n = len(classes)
    pos = rng.uniform([0, 0, 0], [10, 8, 1.5], size=(n, 3)) if positions is None else np.asarray(positions, float)
    counts: dict[str, int] = {}
    objs = []
    for k, c in enumerate(classes):
        i = counts.get(c, 0)
        counts[c] = i + 1
        if covs is None:
            cov = None
        elif np.isscalar(covs):
            cov = np.eye(3) * float(covs) ** 2
        else:
            cov = np.asarray(covs)[k]
        objs.append(ObjectBelief(f"{c}_{i}", c, pos[k], cov))
    return BeliefState(objs, t=t)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def belief_factory():
    return make_belief


@pytest.fixture(scope="session")
def tiny_learned_models(tmp_path_factory):
    """A folder with tiny random OWLv2, SAM2 and ViTPose models (``owlv2/``, ``sam2/``, ``vitpose/``), saved with
    their processors as a user's weights would be; built once per session.  Skips without torch/transformers."""
    pytest.importorskip("torch")
    pytest.importorskip("transformers")
    from tmm_prob.perception.learned.tiny import save_tiny_models

    return save_tiny_models(tmp_path_factory.mktemp("learned_models"))


def load_script(relative_path: str):
    """Import a script of the repository (``experiments/…``, ``benchmarks/…``) as a module, without running it."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / relative_path
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
