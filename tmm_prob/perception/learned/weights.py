"""Finding the networks' weights on disk, choosing the device, and importing torch only when asked.

Weights are never fetched behind the user's back: a model is a local folder (``save_pretrained`` /
``hf download --local-dir``) or a Hugging Face model id already in the local cache, and is loaded with
``local_files_only=True``; only :attr:`LearnedModels.allow_download` (and no ``HF_HUB_OFFLINE``) lets
``from_pretrained`` download.  Anything missing is one :class:`ModelWeightsError` line that names the
model and how to obtain it, raised before any network is built.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import TmmProbError, ValidationError
from ...validation import describe
from .params import DEVICES, MODEL_FOLDERS, MODEL_ROLES, LearnedModels

__all__ = [
    "ModelWeightsError",
    "ModelSource",
    "resolve_model",
    "resolve_models",
    "hf_cache_dir",
    "select_device",
    "require_torch",
]

#: What each role's network is, for messages.
MODEL_KINDS = {"detector": "OWLv2 detector", "segmenter": "SAM2 segmenter", "pose": "ViTPose pose"}
#: The command-line option that sets each role.
ROLE_FLAGS = {"detector": "--detector-model", "segmenter": "--segmenter-model", "pose": "--pose-model"}
_REPO_ID = re.compile(r"^[A-Za-z0-9][\w.-]*(/[A-Za-z0-9][\w.-]*)?$")


class ModelWeightsError(TmmProbError):
    """A network's weights are not on this machine (the one-line message names the model and how to get them)."""


@dataclass(frozen=True)
class ModelSource:
    """Where one network is loaded from.

    Attributes
    ----------
    role : str
        ``detector``, ``segmenter`` or ``pose``.
    name : str
        The folder or model id as given.
    path : str or None
        A local folder holding the model (``config.json``), or None for a model id.
    repo_id : str or None
        The Hugging Face model id, or None for a folder.
    cache_dir : str or None
        The Hugging Face cache a model id is read from.
    local_files_only : bool
        Whether ``from_pretrained`` must stay off the network.
    """

    role: str
    name: str
    path: str | None = None
    repo_id: str | None = None
    cache_dir: str | None = None
    local_files_only: bool = True

    def pretrained_args(self) -> tuple[str, dict[str, Any]]:
        """``(name_or_path, kwargs)`` for ``from_pretrained``."""
        if self.path is not None:
            return self.path, {"local_files_only": True}
        return str(self.repo_id), {"cache_dir": self.cache_dir, "local_files_only": self.local_files_only}


def hf_cache_dir() -> Path:
    """The Hugging Face hub cache, as ``huggingface_hub`` finds it: ``HF_HUB_CACHE``, else
    ``HF_HOME/hub``, else ``$XDG_CACHE_HOME/huggingface/hub`` (``~/.cache/huggingface/hub``)."""
    if os.environ.get("HF_HUB_CACHE"):
        return Path(os.environ["HF_HUB_CACHE"]).expanduser()
    if os.environ.get("HF_HOME"):
        return Path(os.environ["HF_HOME"]).expanduser() / "hub"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path("~/.cache").expanduser())
    return Path(xdg).expanduser() / "huggingface" / "hub"


def _offline() -> bool:
    return any(os.environ.get(k, "").strip().lower() in ("1", "true", "yes", "on")
               for k in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE"))


def _in_cache(repo_id: str, cache_dir: Path) -> bool:
    """Whether the cache holds a snapshot of ``repo_id`` with its ``config.json``."""
    folder = cache_dir / ("models--" + repo_id.replace("/", "--"))
    if not folder.is_dir():
        return False
    ref = folder / "refs" / "main"
    snapshots = folder / "snapshots"
    if ref.is_file():
        candidates = [snapshots / ref.read_text().strip()]
    else:
        candidates = sorted(snapshots.iterdir()) if snapshots.is_dir() else []
    return any((c / "config.json").is_file() for c in candidates)


def _how_to_get(role: str, name: str) -> str:
    sub = MODEL_FOLDERS[role][0]
    repo = name if _REPO_ID.match(name) else f"<{MODEL_KINDS[role].split()[0]} model id>"
    return (f"download it where there is network (hf download {repo} --local-dir DIR/{sub}), copy DIR here and "
            f"pass --model-dir DIR or {ROLE_FLAGS[role]} DIR/{sub} (LearnedModels.model_dir / .{role}), "
            "or point HF_HOME at a Hugging Face cache that holds it")


def _local_source(role: str, name: str, path: Path) -> ModelSource:
    if not path.is_dir():
        raise ModelWeightsError(f"perception 'learned': the {MODEL_KINDS[role]} model folder {str(path)!r} is a file, "
                                f"not a folder; {_how_to_get(role, name)}")
    if not (path / "config.json").is_file():
        raise ModelWeightsError(f"perception 'learned': the {MODEL_KINDS[role]} model folder {str(path)!r} has no "
                                f"config.json (not a saved model); {_how_to_get(role, name)}")
    return ModelSource(role, name, path=str(path.resolve()))


def resolve_model(models: LearnedModels, role: str) -> ModelSource | None:
    """Where ``role``'s network comes from, checked on disk; None for ``segmenter="none"``.

    Raises
    ------
    ModelWeightsError
        The folder does not exist or is not a saved model; ``model_dir`` has no sub-folder for the role
        (:data:`~tmm_prob.perception.learned.params.MODEL_FOLDERS`); or a model id is neither a folder here
        nor in the Hugging Face cache (and downloading is not allowed).
    """
    if not isinstance(models, LearnedModels):
        raise ValidationError(f"models must be a LearnedModels, got {type(models).__name__}")
    if role not in MODEL_ROLES:
        raise ValidationError(f"role must be one of {MODEL_ROLES}, got {describe(role)}")
    if role == "segmenter" and not models.uses_segmenter():
        return None
    name = models.spec(role)
    if name is None:  # model_dir decides
        base = Path(models.model_dir).expanduser()
        if not base.is_dir():
            raise ModelWeightsError(f"perception 'learned': the model folder {models.model_dir!r} (--model-dir) "
                                    f"does not exist; {_how_to_get(role, _default_id(role))}")
        for sub in MODEL_FOLDERS[role]:
            if (base / sub).exists():
                return _local_source(role, str(base / sub), base / sub)
        extra = " (or --segmenter-model none for box masks)" if role == "segmenter" else ""
        raise ModelWeightsError(
            f"perception 'learned': the model folder {models.model_dir!r} has no {MODEL_FOLDERS[role][0]}/ folder for "
            f"the {MODEL_KINDS[role]} model{extra}; {_how_to_get(role, _default_id(role))}")
    path = Path(name).expanduser()
    if path.exists():
        return _local_source(role, name, path)
    cache = hf_cache_dir()
    # a model id is "name" or "owner/name"; anything else (./x, /x, ~/x, a/b/c) can only be a folder
    looks_like_path = name.startswith((".", "/", "~")) or "\\" in name or not _REPO_ID.match(name)
    if not looks_like_path and _in_cache(name, cache):
        return ModelSource(role, name, repo_id=name, cache_dir=str(cache), local_files_only=True)
    if not looks_like_path and models.allow_download and not _offline():
        return ModelSource(role, name, repo_id=name, cache_dir=str(cache), local_files_only=False)
    where = "no such folder" if looks_like_path else f"no such folder, and not in the Hugging Face cache {str(cache)!r}"
    raise ModelWeightsError(f"perception 'learned': the {MODEL_KINDS[role]} model {name!r} is not on this machine "
                            f"({where}); {_how_to_get(role, name)}")


def _default_id(role: str) -> str:
    return LearnedModels().spec(role) or ""


def resolve_models(models: LearnedModels) -> dict[str, ModelSource | None]:
    """:func:`resolve_model` for every role (detector, segmenter, pose), raising at the first missing one."""
    return {role: resolve_model(models, role) for role in MODEL_ROLES}


def require_torch():
    """Import torch and transformers (once) or raise a one-line :class:`~tmm_prob.errors.TmmProbError`."""
    try:
        import torch
        import transformers  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise TmmProbError(f"perception 'learned' needs torch and transformers ({exc.name} is missing): "
                           "pip install -c constraints.txt 'tmm_prob[perception]'") from exc
    return torch


def select_device(device: str = "auto") -> str:
    """The torch device name for ``device`` (one of :data:`~tmm_prob.perception.learned.params.DEVICES`).

    ``auto`` picks ``cuda`` when a CUDA GPU is visible, else ``mps`` (Apple silicon), else ``cpu``; a
    device that is asked for but not available is a :class:`~tmm_prob.errors.ValidationError`.
    """
    if device not in DEVICES:
        raise ValidationError(f"device must be one of {DEVICES}, got {describe(device)}")
    torch = require_torch()
    cuda = bool(torch.cuda.is_available())
    mps = bool(getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available())
    if device == "auto":
        return "cuda" if cuda else ("mps" if mps else "cpu")
    if device == "cuda" and not cuda:
        raise ValidationError("device 'cuda' is not available (torch.cuda.is_available() is False); use auto or cpu")
    if device == "mps" and not mps:
        raise ValidationError("device 'mps' is not available (torch.backends.mps.is_available() is False); "
                              "use auto or cpu")
    return device
