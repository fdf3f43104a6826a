"""Package-level guarantees: a light import, no pickle, the README and CI agree."""

import functools
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "transformers", "open3d", "gtsam", "sentence_transformers", "matplotlib", "cv2", "dask", "pandas")

# Modules that `import tmm_prob` and `tmm-prob --help` must not import (each costs from a tenth of a second to
# several seconds); a submodule counts as its package (scipy.stats._stats_py is scipy.stats).
NOT_AT_START = ("scipy.stats", "scipy.optimize", "torch", "transformers", "open3d", "matplotlib", "pandas")
START_COMMANDS = {
    "import tmm_prob": ("-c", "import tmm_prob"),
    "tmm-prob --help": ("-m", "tmm_prob", "--help"),
}
# The estimation layer may import scipy.special and scipy.optimize, not scipy.stats (its chi-square gates use
# tmm_prob._chi2): a sweep worker pays the import once per process, the demo on every run.
ESTIMATION_COMMAND = ("-c", "import tmm_prob.human, tmm_prob.estimators.factor_graph, tmm_prob.metrics")
# Still imported, through a module-level import outside this file's reach; strict, so the fix shows up as XPASS.
KNOWN_AT_START: dict[tuple[str, str], str] = {}


@functools.cache
def _modules_imported(command: str) -> frozenset[str]:
    """Names of the modules a fresh interpreter imports to run ``command``, read from ``python -X importtime``."""
    args = ESTIMATION_COMMAND if command == "estimation" else START_COMMANDS[command]
    out = subprocess.run([sys.executable, "-X", "importtime", *args],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    # lines read "import time:  <self us> | <cumulative us> | <indent><module>"; the header has no numbers
    rows = (line.split("|") for line in out.stderr.splitlines() if line.startswith("import time:"))
    return frozenset(r[2].strip() for r in rows if len(r) == 3 and r[1].strip().isdigit())


def test_estimation_layer_does_not_import_scipy_stats():
    imported = _modules_imported("estimation")
    assert "tmm_prob.human.inference" in imported and "tmm_prob.estimators.factor_graph" in imported
    assert sorted(m for m in imported if m == "scipy.stats" or m.startswith("scipy.stats.")) == []


def test_chi2_helpers_equal_scipy_stats():
    from scipy.stats import chi2

    from tmm_prob._chi2 import chi2_cdf, chi2_ppf

    for df in (1, 2, 3):
        p = np.array([0.5, 0.9, 0.95, 0.99, 0.997])
        assert np.array_equal(chi2_ppf(p, df), chi2.ppf(p, df))
        x = np.linspace(0.0, 25.0, 51)
        assert np.array_equal(chi2_cdf(x, df), chi2.cdf(x, df))


def _start_cases():
    for command in START_COMMANDS:
        for module in NOT_AT_START:
            reason = KNOWN_AT_START.get((command, module))
            marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
            yield pytest.param(command, module, marks=marks, id=f"{command}-{module}")


@pytest.mark.parametrize(("command", "module"), list(_start_cases()))
def test_start_up_does_not_import(command, module):
    imported = _modules_imported(command)
    assert "tmm_prob" in imported  # the importtime output was read
    offenders = sorted(m for m in imported if m == module or m.startswith(module + "."))
    assert offenders == [], f"{command!r} imports {offenders[:5]}"


def test_import_tmm_prob_imports_no_third_party_package():
    imported = _modules_imported("import tmm_prob")
    assert "tmm_prob" in imported
    assert {m.split(".")[0] for m in imported} & {"numpy", "scipy"} == set()


def test_public_names_load_on_first_use():
    code = (
        "import sys, tmm_prob;"
        "from tmm_prob import *;"
        "missing = [n for n in tmm_prob.__all__ if n not in globals() or n not in dir(tmm_prob)];"
        "print(missing, sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'numpy'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    # every public name imports; they need numpy but not scipy
    assert out.stdout.strip() == "[] ['numpy']", out.stdout


def test_public_names_are_the_defining_objects():
    import tmm_prob
    from tmm_prob import belief, errors, metrics, observation

    assert tmm_prob.smcc is metrics.smcc
    assert tmm_prob.BeliefState is belief.BeliefState
    assert tmm_prob.Frame is observation.Frame
    assert tmm_prob.TmmProbError is errors.TmmProbError
    assert tmm_prob.__version__ == "0.1.0"
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        tmm_prob.no_such_name  # noqa: B018


def test_import_is_light():
    code = (
        "import sys, tmm_prob, tmm_prob.estimators, tmm_prob.world, tmm_prob.metrics;"
        "import tmm_prob.sim, tmm_prob.perception, tmm_prob.human, tmm_prob.assist;"
        "import tmm_prob.perception.learned, tmm_prob.perception.learned.networks, tmm_prob.perception.learned.tiny;"
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_learned_perception_loads_torch_only_with_its_networks():
    """The learned back end's parameters, box geometry and weight look-up (what the CLI and the experiments use
    before any network is built) import none of torch, transformers or the Hugging Face hub client."""
    code = (
        "import sys, tempfile;"
        "from tmm_prob.perception.learned import LearnedModels, LearnedParams, resolve_model, nms_per_class;"
        "from tmm_prob.experiments import RunConfig, make_jobs, Variant;"
        "RunConfig(learned_models=LearnedModels(), learned_params=LearnedParams());"
        "LearnedModels(segmenter='none').spec('segmenter');"
        f"print([m for m in {HEAVY + ('huggingface_hub', 'tokenizers', 'safetensors', 'PIL')!r} if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_no_pickle_in_the_project():
    pattern = re.compile(r"^\s*(import pickle|from pickle|import cPickle|import dill|import joblib)|pickle\.(load|dump)", re.M)
    offenders = [
        str(p.relative_to(ROOT))
        for d in ("tmm_prob", "experiments", "benchmarks")
        for p in (ROOT / d).rglob("*.py")
        if pattern.search(p.read_text())
    ]
    assert offenders == []


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    m = re.search(r"<!-- test-command -->\s*```(?:bash|sh)?\n(.+?)\n```", readme, re.S)
    assert m, "README.md must mark its test command with <!-- test-command -->"
    command = m.group(1).strip()
    assert command in ci
