"""Package-level guarantees: a light import, no pickle, the README and CI agree."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "transformers", "open3d", "gtsam", "sentence_transformers", "matplotlib", "cv2", "dask")


def test_import_is_light():
    code = (
        "import sys, tmm_prob, tmm_prob.estimators, tmm_prob.world, tmm_prob.metrics;"
        "import tmm_prob.sim, tmm_prob.perception, tmm_prob.human, tmm_prob.assist;"
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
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
