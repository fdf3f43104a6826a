"""Experiments: run episodes through both estimators, sweeps and ablations, results in open formats.

This is the layer the CLI and the notebooks call (evo's ``main_ape.ape``
pattern): plain functions that return result objects.  Nothing here parses
arguments or plots.

One simulation stream feeds many *variants* at once — a variant is an
estimator (``factor_graph`` or ``deterministic``) together with the object
detection back end, the person-pose back end and the trajectory mode of the
human-belief inference — so that every variant sees identical frames, and an
ablation costs one simulation per seed instead of one per row.  Perception
back ends and robot estimators are shared between the variants that use the
same ones.

Figures of merit per frame (DESIGN section 2), metres per object:

* ``smcc_inference`` — SMCC(β̂_human, β_human), the inference error (headline);
* ``smcc_human_truth`` — SMCC(β_human, β_true), how wrong the person is;
* ``smcc_robot`` — SMCC(β_robot, β_true), how wrong the robot is;
* for the probabilistic estimator also ``coverage_robot`` / ``nees_robot``
  (calibration of β_robot against β_true), ``coverage_human`` (β_human inside
  the 95 % region of β̂_human), ``expected_smcc_inference_mean`` / ``_std``
  (SMCC(β̂_human, β_human) of a draw from the belief, with its spread) and
  ``predicted_smcc_inference_mean`` / ``_std`` (the error β̂_human predicts for its own
  point estimate, without the truth: :func:`~tmm_prob.metrics.predicted_smcc`).

Results save as ``config.json``, ``frames.csv`` (+ ``frames.parquet``),
``summary.json``, ``events.json`` and belief JSON files under ``beliefs/``,
plus the occupancy grid in map_server format — no pickle.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .belief import BeliefState, load_belief, save_belief
from .errors import FormatError, ValidationError
from .estimators.base import UpdateResult, read_belief
from .metrics import coverage, expected_smcc, gospa, nees, predicted_smcc, smcc_per_object
from .validation import check_int
from .world.occupancy import OccupancyGrid, load_map, save_map

__all__ = [
    "ESTIMATORS",
    "TRAJECTORY_MODES",
    "PERCEPTION_CHOICES",
    "Variant",
    "RunConfig",
    "VariantResult",
    "EpisodeResult",
    "run_episode",
    "run_comparison",
    "run_variants",
    "default_render_threads",
    "default_sim_process",
    "load_result",
    "RESULT_FORMAT_VERSION",
    "ablation_variants",
    "make_jobs",
    "sweep_job",
    "run_sweep",
    "SweepInterrupted",
    "finished_job",
    "save_rows",
    "load_rows",
    "make_perception",
    "check_perception",
    "LEARNED",
    "make_robot_estimator",
    "make_human_pipeline",
    "person_model",
    "class_sizes_m",
]

logger = logging.getLogger(__name__)

ESTIMATORS = ("factor_graph", "deterministic")
TRAJECTORY_MODES = ("astar", "ground_truth", "none")
#: Perception back ends: ground truth, a noise-model preset (``noise_model`` = ``noise_model:paper_like``), learned.
#: A variant also takes ``noise_model:<noise spec>``, a preset with scaled failure rates
#: (:meth:`~tmm_prob.perception.NoiseModelParams.from_spec`, e.g. ``noise_model:paper_like@s=2``).
PERCEPTION_CHOICES = ("ground_truth", "noise_model", "noise_model:clean", "noise_model:paper_like",
                      "noise_model:cluttered", "noise_model:hard", "learned")
#: The perception spec of the learned back end (OWLv2 + SAM2 + ViTPose; needs model weights).
LEARNED = "learned"
RESULT_FORMAT_VERSION = 1
#: Manifest kinds that hold a result: a bare result folder and a report folder (a result plus its report).
RESULT_KINDS = ("result", "report")


def _normalise_perception(spec: str, field_name: str) -> str:
    if spec == "noise_model":
        spec = "noise_model:paper_like"
    if spec in ("gt", "GT"):
        spec = "ground_truth"
    if isinstance(spec, str) and spec.startswith("noise_model:") and "@" in spec:
        from .perception.noise_model import noise_spec, parse_noise_spec

        preset, scales = parse_noise_spec(spec.split(":", 1)[1])
        return "noise_model:" + noise_spec(preset, **scales)
    if spec not in PERCEPTION_CHOICES:
        raise ValidationError(f"{field_name} must be one of {PERCEPTION_CHOICES}, got {spec!r}")
    return spec


@dataclass(frozen=True)
class Variant:
    """One pipeline configuration fed from the shared stream.

    Attributes
    ----------
    estimator : {"factor_graph", "deterministic"}
    detection : str
        Object detection back end (see :data:`PERCEPTION_CHOICES`).
    pose : str
        Person-pose back end (keypoints → sightings), same choices.
    trajectory : {"astar", "ground_truth", "none"}
        How the human inference fills the gaps between sightings.
    """

    estimator: str = "factor_graph"
    detection: str = "ground_truth"
    pose: str = "ground_truth"
    trajectory: str = "astar"

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ValidationError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.trajectory not in TRAJECTORY_MODES:
            raise ValidationError(f"trajectory must be one of {TRAJECTORY_MODES}, got {self.trajectory!r}")
        object.__setattr__(self, "detection", _normalise_perception(self.detection, "detection"))
        object.__setattr__(self, "pose", _normalise_perception(self.pose, "pose"))

    @property
    def name(self) -> str:
        """A short unique label, e.g. ``factor_graph|ground_truth|ground_truth|astar``."""
        return "|".join((self.estimator, self.detection, self.pose, self.trajectory))


@dataclass(frozen=True)
class RunConfig:
    """What to simulate and how to score it.

    Attributes
    ----------
    scenario : str
        ``ParentsAreOut``, ``StaticWalkthrough`` or ``CleanUp``.
    seed : int
        Seeds the simulation and every noise model (derived per back end).
    household : str
        Built-in household name or a JSON path.
    duration_s : float or None
        Episode length, seconds (None: the scenario's default).
    rate_hz : float
        Frames per second.
    metrics_every : int
        Compute the costlier figures (coverage, NEES, expected SMCC) every this many frames (and at the
        last) — on scored frames only, so make it a multiple of ``curve_every``.
    curve_every : int
        Score the SMCC curves every this many frames (and at the last); 1 = every frame.
    expected_smcc_samples : int
        Monte Carlo samples of the expected SMCC.
    checkpoints : int
        Evenly spaced instants at which beliefs are kept (for active assistance).
    learned_models : LearnedModels or None
        Where the ``learned`` back end's weights are (:class:`~tmm_prob.perception.learned.LearnedModels`;
        None: the default model ids).  A dict is converted.
    learned_params : LearnedParams or None
        The ``learned`` back end's thresholds and settings (None: the paper's).  A dict is converted.
        Both are left out of :meth:`to_dict` when None, so a config without them keeps its old hash.
    """

    scenario: str = "ParentsAreOut"
    seed: int = 0
    household: str = "default"
    duration_s: float | None = None
    rate_hz: float = 10.0
    metrics_every: int = 5
    curve_every: int = 1
    expected_smcc_samples: int = 64
    checkpoints: int = 6
    learned_models: Any = None
    learned_params: Any = None

    def __post_init__(self) -> None:
        check_int(self.seed, "seed")
        if self.learned_models is not None or self.learned_params is not None:
            from .perception.learned import LearnedModels, LearnedParams

            for name, cls in (("learned_models", LearnedModels), ("learned_params", LearnedParams)):
                value = getattr(self, name)
                if value is not None:
                    object.__setattr__(self, name, cls.from_dict(value))
        if self.duration_s is not None and not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValidationError(f"duration_s must be > 0, got {self.duration_s!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValidationError(f"rate_hz must be > 0, got {self.rate_hz!r}")
        for name in ("metrics_every", "curve_every", "expected_smcc_samples", "checkpoints"):
            check_int(getattr(self, name), name, 1)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for name in ("learned_models", "learned_params"):
            if d[name] is None:
                del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - known
        if unknown:
            raise ValidationError(f"unknown config field(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**d)


@dataclass
class VariantResult:
    """The outcome of one variant over one episode.

    Attributes
    ----------
    variant : Variant
    frames : dict of str -> list
        Per-frame figures of merit (columns of equal length; NaN where not computed).
    events : list of dict
        Sightings, relocations and missing flags (``t``, ``kind``, ``object_id`` ...).
    beliefs : dict of str -> BeliefState
        Final ``robot`` and ``human_inferred`` beliefs.
    checkpoints : list of dict
        ``{"t": float, "robot": BeliefState, "human_inferred": BeliefState}``.
    inferred_path : ndarray, shape (N, 3)
        ``(t, x, y)`` of the person's inferred trajectory.
    timings : dict of str -> float
        Seconds spent in the robot estimator and the human inference.
    stats : dict of str -> int
        The estimators' counters.
    """

    variant: Variant
    frames: dict[str, list]
    events: list[dict]
    beliefs: dict[str, BeliefState]
    checkpoints: list[dict]
    inferred_path: np.ndarray
    timings: dict[str, float]
    stats: dict[str, int]

    def frame_table(self):
        """Per-frame results as a pandas DataFrame (one row per frame)."""
        import pandas as pd

        df = pd.DataFrame(self.frames)
        for k, v in asdict(self.variant).items():
            df[k] = v
        return df

    def summary(self) -> dict[str, Any]:
        """Final and mean figures of merit of this variant."""
        out: dict[str, Any] = dict(asdict(self.variant))
        f = self.frames
        for col in ("smcc_inference", "smcc_human_truth", "smcc_robot"):
            vals = np.asarray(f[col], float)
            out[f"final_{col}"] = float(vals[-1]) if len(vals) else float("nan")
            out[f"mean_{col}"] = float(np.nanmean(vals)) if len(vals) else float("nan")
        for col in ("coverage_robot", "nees_robot", "coverage_human", "expected_smcc_inference_mean",
                    "expected_smcc_inference_std", "predicted_smcc_inference_mean", "predicted_smcc_inference_std"):
            vals = np.asarray(f.get(col, []), float)
            finite = vals[np.isfinite(vals)]
            out[f"final_{col}"] = float(finite[-1]) if len(finite) else float("nan")
        out["robot_update_ms_median"] = float(np.nanmedian(f["robot_update_ms"])) if f["robot_update_ms"] else float("nan")
        out.update({f"time_{k}_s": v for k, v in self.timings.items()})
        return out


@dataclass
class EpisodeResult:
    """Everything a run produced: the variants' results and the shared ground truth.

    Attributes
    ----------
    config : RunConfig
    variants : dict of str -> VariantResult
        Keyed by :attr:`Variant.name`.
    truth : dict of str -> BeliefState
        Final ``true`` state and ``human_true`` (β_human).
    truth_checkpoints : list of dict
        ``{"t", "true", "human_true"}`` at the checkpoints.
    person_path : ndarray, shape (T, 3)
        ``(t, x, y)`` of the person's true path.
    grid : OccupancyGrid
    sim_events : list of dict
        The simulator's relocation events.
    timings : dict of str -> float
        Seconds: ``simulation``, ``perception``, ``metrics``, ``total``.
    sim_stats : dict
    """

    config: RunConfig
    variants: dict[str, VariantResult]
    truth: dict[str, BeliefState]
    truth_checkpoints: list[dict]
    person_path: np.ndarray
    grid: OccupancyGrid
    sim_events: list[dict]
    timings: dict[str, float]
    sim_stats: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> VariantResult:
        """A variant by full name, or by estimator name when only one variant uses it."""
        if key in self.variants:
            return self.variants[key]
        hits = [v for v in self.variants.values() if v.variant.estimator == key]
        if len(hits) == 1:
            return hits[0]
        raise KeyError(f"no single variant {key!r}; have {list(self.variants)}")

    def to_dataframe(self):
        """All variants' per-frame results in one long pandas DataFrame (with the config columns)."""
        import pandas as pd

        df = pd.concat([v.frame_table() for v in self.variants.values()], ignore_index=True)
        df["scenario"] = self.config.scenario
        df["seed"] = self.config.seed
        df["household"] = self.config.household
        return df

    def summary(self) -> list[dict[str, Any]]:
        """One row per variant: final / mean figures of merit, with the config."""
        rows = []
        for v in self.variants.values():
            row = {"scenario": self.config.scenario, "seed": self.config.seed, "household": self.config.household}
            row.update(v.summary())
            rows.append(row)
        return rows

    # -- I/O ---------------------------------------------------------------------
    def save(self, directory: str | Path, overwrite: bool = False) -> Path:
        """Write the result to ``directory`` in open formats, all at once; returns the directory.

        The folder is built in a temporary sibling and renamed into place with its manifest
        (:func:`~tmm_prob.io.atomic_directory`): an interrupted save leaves nothing a reader accepts.
        An existing folder is replaced only with ``overwrite``, or when it holds a complete result
        of the same config (rewriting it reproduces it); checked before anything is written.
        """
        from .io import atomic_directory, same_output

        replace_ok = overwrite or same_output(directory, RESULT_KINDS, self.config.to_dict())
        with atomic_directory(directory, "result", self.config.to_dict(), overwrite=replace_ok) as tmp:
            self.write_files(tmp)
        return Path(directory)

    def write_files(self, directory: str | Path) -> Path:
        """Write the result's files into the existing folder ``directory`` (no manifest; :meth:`save` is
        the atomic way).  Used by :meth:`save` and by the report writer."""
        out = Path(directory)
        (out / "beliefs").mkdir(parents=True, exist_ok=True)
        meta = {
            "format": "tmm_prob.result",
            "format_version": RESULT_FORMAT_VERSION,
            "config": self.config.to_dict(),
            "variants": {k: asdict(v.variant) for k, v in self.variants.items()},
            "timings": self.timings,
            "sim_stats": {k: (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in self.sim_stats.items()},
        }
        (out / "config.json").write_text(json.dumps(meta, indent=1))
        (out / "summary.json").write_text(json.dumps(self.summary(), indent=1))
        df = self.to_dataframe()
        df.to_csv(out / "frames.csv", index=False)
        try:
            df.to_parquet(out / "frames.parquet", index=False)
        except ImportError:  # pragma: no cover - pyarrow is a core dependency
            logger.info("pyarrow missing: frames.parquet not written")
        events = {
            "simulator": self.sim_events,
            "variants": {k: v.events for k, v in self.variants.items()},
        }
        (out / "events.json").write_text(json.dumps(events, indent=1, default=float))
        extra = {
            "person_path": self.person_path.tolist(),
            "inferred_paths": {k: v.inferred_path.tolist() for k, v in self.variants.items()},
            "variant_timings": {k: v.timings for k, v in self.variants.items()},
            "variant_stats": {k: v.stats for k, v in self.variants.items()},
        }
        (out / "paths.json").write_text(json.dumps(extra))
        save_map(self.grid, out / "map.yaml")
        for name, b in self.truth.items():
            save_belief(b, out / "beliefs" / f"final_{name}.json")
        for k, cp in enumerate(self.truth_checkpoints):
            for name in ("true", "human_true"):
                save_belief(cp[name], out / "beliefs" / f"checkpoint_{k}_{name}.json")
        for key, v in self.variants.items():
            tag = _file_tag(key)
            for name, b in v.beliefs.items():
                save_belief(b, out / "beliefs" / f"final_{name}{tag}.json")
            for k, cp in enumerate(v.checkpoints):
                for name in ("robot", "human_inferred"):
                    save_belief(cp[name], out / "beliefs" / f"checkpoint_{k}_{name}{tag}.json")
        return out


def _file_tag(variant_name: str) -> str:
    """File-name suffix of a variant: none for the default factor-graph pipeline, else the label."""
    if variant_name == Variant().name:
        return ""
    return "__" + variant_name.replace("|", "__").replace(":", "-")


def load_result(directory: str | Path) -> EpisodeResult:
    """Read a result written by :meth:`EpisodeResult.save` (or a report folder of :func:`~tmm_prob.report.write_report`).

    Only the files the folder's manifest lists are read, so nothing written into the folder later
    (an older run's checkpoints, say) is mixed in.

    Raises
    ------
    FormatError
        If the folder is incomplete (no manifest: interrupted), was changed after it was written, or is
        not a result of a supported version; the one-line message names the file and the field.
    """
    import pandas as pd

    from .io import read_json, read_manifest

    d = Path(directory)
    files = set(read_manifest(d, RESULT_KINDS)["files"])
    meta = read_json(d / "config.json", "result config")
    if not isinstance(meta, dict) or meta.get("format") != "tmm_prob.result":
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise FormatError(f"{d / 'config.json'}: field 'format' must be 'tmm_prob.result', got {got!r}")
    if meta.get("format_version") != RESULT_FORMAT_VERSION:
        raise FormatError(f"{d / 'config.json'}: field 'format_version' must be {RESULT_FORMAT_VERSION}, "
                          f"got {meta.get('format_version')!r}")

    def belief(name: str):
        rel = f"beliefs/{name}.json"
        if rel not in files:
            raise FormatError(f"{d} is incomplete: {rel} is not in its manifest")
        return load_belief(d / rel)

    def checkpoints(stem: str, names: tuple[str, str]) -> list[dict]:
        out, k = [], 0
        while f"beliefs/checkpoint_{k}_{names[0]}{stem}.json" in files:
            cp = {n: belief(f"checkpoint_{k}_{n}{stem}") for n in names}
            cp["t"] = cp[names[0]].t
            out.append(cp)
            k += 1
        return out

    try:
        config = RunConfig.from_dict(meta["config"])
        try:
            df = pd.read_csv(d / "frames.csv")
        except (ValueError, OSError, pd.errors.ParserError) as exc:
            raise FormatError(f"{d / 'frames.csv'} cannot be read: {str(exc).splitlines()[0]}") from None
        events = read_json(d / "events.json", "result events")
        extra = read_json(d / "paths.json", "result paths")
        variants: dict[str, VariantResult] = {}
        vcols = list(Variant.__dataclass_fields__)
        for key, vd in meta["variants"].items():
            variant = Variant(**vd)
            sub = df[(df[vcols] == pd.Series(vd)).all(axis=1)]
            frames = {c: sub[c].tolist() for c in sub.columns if c not in vcols + ["scenario", "seed", "household"]}
            tag = _file_tag(key)
            beliefs = {name: belief(f"final_{name}{tag}") for name in ("robot", "human_inferred")}
            variants[key] = VariantResult(
                variant, frames, events["variants"].get(key, []), beliefs,
                checkpoints(tag, ("robot", "human_inferred")),
                np.asarray(extra["inferred_paths"].get(key, []), float).reshape(-1, 3),
                extra["variant_timings"].get(key, {}), extra["variant_stats"].get(key, {}),
            )
        truth = {name: belief(f"final_{name}") for name in ("true", "human_true")}
        return EpisodeResult(
            config, variants, truth, checkpoints("", ("true", "human_true")),
            np.asarray(extra["person_path"], float).reshape(-1, 3),
            load_map(d / "map.yaml"), events["simulator"], meta.get("timings", {}), meta.get("sim_stats", {}),
        )
    except FormatError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else ""
        raise FormatError(f"result {d} is malformed: {type(exc).__name__}: {msg}") from None


# --------------------------------------------------------------------------------------------
# Building the pipelines
# --------------------------------------------------------------------------------------------
def _derived_seed(seed: int, label: str) -> np.random.SeedSequence:
    """A reproducible, label-specific seed (so that each back end has its own stream)."""
    import zlib

    return np.random.SeedSequence([int(seed), zlib.crc32(label.encode())])


def make_perception(spec: str, seed: int, learned_models: Any = None, learned_params: Any = None):
    """A perception back end from its spec (``ground_truth``, ``noise_model:<preset>``, ``learned``).

    ``learned`` loads OWLv2, SAM2 and ViTPose from ``learned_models`` (a
    :class:`~tmm_prob.perception.learned.LearnedModels`; None: the default model ids) with
    ``learned_params``; weights that are not on this machine are a one-line
    :class:`~tmm_prob.perception.learned.ModelWeightsError` naming the model and how to obtain it.
    """
    from .perception import GroundTruthPerception, NoiseModelPerception

    spec = _normalise_perception(spec, "perception")
    if spec == "ground_truth":
        return GroundTruthPerception()
    if spec.startswith("noise_model:"):
        preset = spec.split(":", 1)[1]
        return NoiseModelPerception(preset, rng=np.random.default_rng(_derived_seed(seed, spec)))
    from .perception.learned import LearnedPerception

    return LearnedPerception(learned_models, learned_params)


def check_perception(config: RunConfig, variants: Sequence[Variant]) -> None:
    """Refuse, before any work, variants whose ``learned`` back end has no weights on this machine.

    Raises
    ------
    ModelWeightsError
        One line naming the missing model and how to obtain it (nothing is loaded; no torch import).
    """
    if any(LEARNED in (v.detection, v.pose) for v in variants):
        from .perception.learned import LearnedModels, resolve_models

        resolve_models(config.learned_models or LearnedModels())


def make_robot_estimator(kind: str):
    """The robot estimator of a variant."""
    if kind == "factor_graph":
        from .estimators.factor_graph import FactorGraphEstimator, FactorGraphParams

        return FactorGraphEstimator(FactorGraphParams())
    if kind == "deterministic":
        from .estimators.deterministic import DeterministicEstimator

        return DeterministicEstimator()
    raise ValidationError(f"estimator must be one of {ESTIMATORS}, got {kind!r}")


#: Eye-level pitch of the person's view, radians (the simulated person walks with the head pitched down ~17°).
PERSON_VIEW_PITCH_RAD = -0.3
#: Range beyond which the person is assumed not to notice objects, metres.
PERSON_VIEW_RANGE_M = 6.0


def person_model(camera, min_pixels: int = 20, trajectory: str = "astar"):
    """The human-inference parameters and per-class ranges for a person who sees like ``camera``.

    The person's view is modelled as a pinhole camera of the same field of view, pitched by
    :data:`PERSON_VIEW_PITCH_RAD`; an object counts as noticeable out to the distance at which it
    still covers ``min_pixels`` pixels (its size from the class catalogue).

    Returns
    -------
    params : HumanInferenceParams
    class_range_m : dict of str -> float
    """
    import math

    from .human.inference import HumanInferenceParams
    from .human.visibility import class_ranges_for_camera, params_for_camera

    vis = params_for_camera(camera, pitch_deg=math.degrees(PERSON_VIEW_PITCH_RAD), range_m=PERSON_VIEW_RANGE_M)
    ranges = class_ranges_for_camera(camera, class_sizes_m(), min_pixels)
    return HumanInferenceParams(trajectory_mode=trajectory, visibility=vis), ranges


def class_sizes_m() -> dict[str, list[float]]:
    """Per class, the box size (x, y, z) of the class catalogue (``tmm_prob/data/object_classes.json``), metres."""
    from .sim.household import object_models

    return {c: list(m["size_m"]) for c, m in object_models().items()}


def make_human_pipeline(kind: str, robot_estimator, grid: OccupancyGrid, trajectory: str, camera,
                        sight_grid: OccupancyGrid | None = None, min_pixels: int = 20, house_mesh=None,
                        places=None, overrides: dict | None = None):
    """The human-belief pipeline of a variant (probabilistic or the deterministic baseline), on identical settings.

    The probabilistic person model places what the person sees on its visible surface (the class sizes)
    and, given the house as a triangle mesh (``house_mesh``, the robot's 3-D map), renders the
    person's view from it under each gaze hypothesis; the baseline keeps the paper's cone.
    ``places`` (:class:`~tmm_prob.human.prism.Places`, e.g. from :func:`household_places`) are the
    detours of its path hypotheses between sightings; ``overrides`` replaces fields of its
    :class:`~tmm_prob.human.inference.HumanInferenceParams` (the baseline ignores them).
    """
    from .human.deterministic import DeterministicHumanBelief
    from .human.inference import HumanBeliefInference
    from .human.rendered import RenderedView, RenderedViewParams

    params, ranges = person_model(camera, min_pixels, trajectory)
    if kind == "factor_graph":
        from dataclasses import replace

        sizes = class_sizes_m()
        view = (None if house_mesh is None else
                RenderedView(house_mesh, camera, sizes, RenderedViewParams(min_pixels=min_pixels)))
        return HumanBeliefInference(robot_estimator, grid, replace(params, **(overrides or {})),
                                    sight_grid=sight_grid, class_range_m=ranges, class_size_m=sizes,
                                    rendered_view=view, places=places)
    return DeterministicHumanBelief(robot_estimator, grid, params, sight_grid=sight_grid, class_range_m=ranges)


def household_places(household):
    """The places where a person stops and looks in ``household`` (its furniture's stop points), as
    :class:`~tmm_prob.human.prism.Places`: the detours of the human inference's path hypotheses."""
    from .human.prism import Places

    _, xy, look = household.stop_points()
    return Places(xy, look)


class _Sized:
    """An iterable with a length, so that a progress bar (tqdm) shows the total and an ETA."""

    def __init__(self, iterable: Iterable, n: int) -> None:
        self._it, self._n = iterable, int(n)

    def __len__(self) -> int:
        return self._n

    def __iter__(self):
        return iter(self._it)


def _checkpoint_steps(n_steps: int, k: int) -> list[int]:
    """``k`` evenly spaced step indices ending at the last step."""
    return sorted({int(round(x)) for x in np.linspace(n_steps / k, n_steps, k) - 1})


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------
def default_render_threads(limit: int = 4) -> int:
    """Threads for the simulator's ray casts in a single-episode run: this machine's cores, at most ``limit``.

    A sweep's workers each render with one thread (the cores go to the episodes); one episode on its own may
    use the machine.  Ray casting is exact per ray, so the images do not depend on the number.
    """
    import os

    return max(1, min(int(limit), os.cpu_count() or 1))


def default_sim_process() -> bool:
    """Whether a single-episode run simulates in a child process (:func:`run_variants` ``sim_process``): when
    this machine has a second core for it."""
    import os

    return (os.cpu_count() or 1) > 1


def run_variants(
    config: RunConfig,
    variants: Sequence[Variant],
    progress: Callable[[Iterable], Iterable] | None = None,
    episode: Any | None = None,
    render_threads: int = 1,
    sim_process: bool = False,
) -> EpisodeResult:
    """Simulate (or replay) one episode and feed it to every variant.

    Parameters
    ----------
    config : RunConfig
    variants : sequence of Variant
        Distinct variants; they share perception back ends and robot estimators where they can.
    progress : callable, optional
        Wraps the step iterator (e.g. ``tqdm``); the CLI passes a progress bar.
    episode : Episode, optional
        A stored episode (:func:`tmm_prob.sim.load_episode`, with frames) to replay instead of simulating.
    render_threads : int
        Threads the simulator's ray casts may use (:class:`~tmm_prob.sim.render.RenderParams` ``nthreads``;
        the images are the same for any number; :func:`default_render_threads` for a run on its own).
    sim_process : bool
        Simulate in a child process (:class:`~tmm_prob.sim.process.ProcessEpisodeStream`), so that the
        simulation runs on another core beside the estimation; the steps, and so every result, are the same.
        For a run on its own; a sweep's workers already fill the cores.

    Returns
    -------
    EpisodeResult
    """
    from .human.trajectory import trajectory_from_poses
    from .sim import iter_episode
    from .sim.person import eye_point

    if not isinstance(config, RunConfig):
        raise ValidationError(f"config must be a RunConfig, got {type(config).__name__}")
    variants = list(dict.fromkeys(variants))
    if not variants:
        raise ValidationError("variants must not be empty")
    render_threads = check_int(render_threads, "render_threads", 1)
    check_perception(config, variants)
    t_start = time.perf_counter()
    if episode is None:
        from dataclasses import replace as _replace

        from .sim.simulator import SimParams

        sim = SimParams()
        sim = _replace(sim, render=_replace(sim.render, nthreads=render_threads))
        if sim_process:
            from .sim.process import ProcessEpisodeStream

            # the estimators read only the robot's frames
            stream = ProcessEpisodeStream(config.scenario, config.seed, config.household, config.duration_s,
                                          config.rate_hz, params=sim, agents=("robot",))
        else:
            stream = iter_episode(config.scenario, config.seed, config.household, config.duration_s,
                                  config.rate_hz, params=sim)
        n_steps = stream.n_steps
        steps: Iterable = stream
    else:
        stream = episode
        steps = episode.steps
        n_steps = len(episode.steps)
        if n_steps == 0 or episode.steps[0].robot_frame is None:
            raise ValidationError("episode must hold rendered robot frames (load_episode of an episode saved with frames)")
    grid = stream.grid
    # walls and tall furniture block sight at eye level; low furniture blocks walking only
    sight_grid = stream.household.occupancy_grid(grid.resolution, min_height_m=1.5)
    house_mesh = stream.household.static_mesh()  # the robot's 3-D map of the house (walls, floor, furniture)
    places = household_places(stream.household)  # where people stop and look: the furniture's stop points
    from .world.geometry import CameraIntrinsics

    camera = CameraIntrinsics.from_dict(stream.config["camera"])
    min_pixels = int(stream.config.get("params", {}).get("min_object_pixels", 20))

    # shared components ------------------------------------------------------
    perceptions = {spec: make_perception(spec, config.seed, config.learned_models, config.learned_params)
                   for v in variants for spec in (v.detection, v.pose)}
    robots = {(v.estimator, v.detection): None for v in variants}
    for key in robots:
        est = make_robot_estimator(key[0])
        est.initialize(stream.initial_robot_belief)
        robots[key] = est
    humans = {}
    for v in variants:
        h = make_human_pipeline(v.estimator, robots[(v.estimator, v.detection)], grid, v.trajectory, camera,
                                sight_grid, min_pixels, house_mesh, places)
        h.initialize(stream.initial_person_belief)
        humans[v] = h

    cps = set(_checkpoint_steps(n_steps, config.checkpoints))
    cols = ("t", "smcc_inference", "smcc_human_truth", "smcc_robot", "coverage_robot", "nees_robot",
            "coverage_human", "expected_smcc_inference_mean", "expected_smcc_inference_std",
            "predicted_smcc_inference_mean", "predicted_smcc_inference_std",
            "n_observations", "n_sightings", "robot_update_ms", "human_update_ms")
    frames = {v: {c: [] for c in cols} for v in variants}
    events = {v: [] for v in variants}
    checkpoints = {v: [] for v in variants}
    paths = {v: [] for v in variants}
    timings = {v: {"robot_s": 0.0, "human_s": 0.0} for v in variants}
    truth_cps: list[dict] = []
    person_path = []
    pose_times: list[float] = []
    pose_eyes: list[np.ndarray] = []
    pose_heads: list[float] = []
    last_sighting_t = {v: None for v in variants}
    t_perception = t_metrics = 0.0
    rng = np.random.default_rng(_derived_seed(config.seed, "metrics"))
    step = None
    wrap = progress or (lambda it: it)
    for k, step in enumerate(wrap(_Sized(steps, n_steps))):
        t = float(step.t)
        pp = step.person_pose
        person_path.append((t, pp.x, pp.y))
        pose_times.append(t)
        pose_eyes.append(eye_point(pp))
        pose_heads.append(pp.yaw + pp.head_yaw)
        frame = step.robot_frame
        sensor = frame.sensor_view()
        # perception, once per back end
        t0 = time.perf_counter()
        perceived = {spec: p.perceive(frame) for spec, p in perceptions.items()}
        t_perception += time.perf_counter() - t0
        # robot estimators, once per (estimator, detection)
        results: dict[tuple[str, str], UpdateResult] = {}
        robot_ms: dict[tuple[str, str], float] = {}
        for key, est in robots.items():
            obs = perceived[key[1]][0]
            t0 = time.perf_counter()
            results[key] = est.update(obs, t, sensor)
            robot_ms[key] = 1e3 * (time.perf_counter() - t0)
        # the frames scored for the curves (and, every metrics_every of them, for calibration)
        scored = (k % config.curve_every == 0) or k == n_steps - 1
        # human pipelines
        for v, h in humans.items():
            key = (v.estimator, v.detection)
            res = results[key]
            timings[v]["robot_s"] += robot_ms[key] / 1e3
            t0 = time.perf_counter()
            h.observe_robot(res, sensor)
            sightings = perceived[v.pose][1]
            for s in sightings:
                poses = None
                if v.trajectory == "ground_truth":
                    t_prev = last_sighting_t[v]
                    lo = 0 if t_prev is None else int(np.searchsorted(pose_times, t_prev, side="right"))
                    poses = trajectory_from_poses(pose_times[lo:], np.array(pose_eyes[lo:]), pose_heads[lo:],
                                                  t_start=t_prev)
                verdict = h.on_sighting(s, poses)
                if verdict not in ("gated", "skipped"):
                    last_sighting_t[v] = s.t
                    events[v].append({"t": t, "kind": "sighting", "x": float(s.position[0]),
                                      "y": float(s.position[1]), "verdict": verdict})
                    traj = h.last_trajectory
                    if traj is not None and len(traj):
                        # of several path hypotheses, the most probable one is drawn
                        keep = (np.ones(len(traj), dtype=bool) if traj.branch is None
                                else traj.branch == int(np.argmax(traj.branch_weights)))
                        paths[v].extend((float(a), float(b), float(c)) for a, b, c in
                                        zip(traj.times[keep], traj.eyes[keep, 0], traj.eyes[keep, 1]))
            dt_h = time.perf_counter() - t0
            timings[v]["human_s"] += dt_h
            for oid in res.relocated:
                events[v].append({"t": t, "kind": "relocation", "object_id": oid})
            for oid in res.missing:
                events[v].append({"t": t, "kind": "missing", "object_id": oid})
            if scored:
                f = frames[v]
                f["t"].append(t)
                f["n_observations"].append(len(perceived[v.detection][0]))
                f["n_sightings"].append(len(sightings))
                f["robot_update_ms"].append(robot_ms[key])
                f["human_update_ms"].append(1e3 * dt_h)
        # metrics
        t0 = time.perf_counter()
        full = (k % config.metrics_every == 0) or k == n_steps - 1
        # what several variants share is scored once: the person's true belief against the truth, and each
        # robot estimator's belief (variants of one estimator and detection share it)
        human_truth = smcc_per_object(step.person_belief, step.true_state) if scored else np.nan
        robot_scored: dict[tuple[str, str], tuple[BeliefState, float]] = {}
        for v, h in humans.items():
            if not scored:
                if k in cps:
                    checkpoints[v].append({"t": t, "robot": robots[(v.estimator, v.detection)].belief(),
                                           "human_inferred": h.belief()})
                continue
            key = (v.estimator, v.detection)
            if key not in robot_scored:
                b = read_belief(robots[key])  # scored now; a checkpoint keeps a copy
                robot_scored[key] = (b, smcc_per_object(b, step.true_state))
            robot_b, robot_smcc = robot_scored[key]
            human_b = h.belief()
            f = frames[v]
            f["smcc_inference"].append(smcc_per_object(human_b, step.person_belief))
            f["smcc_human_truth"].append(human_truth)
            f["smcc_robot"].append(robot_smcc)
            prob = v.estimator == "factor_graph" and full
            f["coverage_robot"].append(coverage(robot_b, step.true_state, statuses=("tracked",)) if prob else np.nan)
            f["nees_robot"].append(nees(robot_b, step.true_state) if prob else np.nan)
            f["coverage_human"].append(coverage(human_b, step.person_belief, rng=rng, n_samples=400) if prob else np.nan)
            if prob:
                m, s = expected_smcc(human_b, step.person_belief, n_samples=config.expected_smcc_samples, rng=rng)
                pm, ps = predicted_smcc(human_b, n_samples=config.expected_smcc_samples, rng=rng)
            else:
                m = s = pm = ps = np.nan
            f["expected_smcc_inference_mean"].append(m)
            f["expected_smcc_inference_std"].append(s)
            f["predicted_smcc_inference_mean"].append(pm)
            f["predicted_smcc_inference_std"].append(ps)
            if k in cps:
                checkpoints[v].append({"t": t, "robot": robot_b.copy(), "human_inferred": human_b})
        if k in cps:
            truth_cps.append({"t": t, "true": step.true_state.copy(), "human_true": step.person_belief.copy()})
        t_metrics += time.perf_counter() - t0
    if step is None:
        raise ValidationError("the episode has no steps")
    t_total = time.perf_counter() - t_start

    out: dict[str, VariantResult] = {}
    for v, h in humans.items():
        est = robots[(v.estimator, v.detection)]
        stats = {f"robot.{a}": int(b) for a, b in est.stats.items()}
        stats.update({f"human.{a}": int(b) for a, b in h.stats.items()})
        stats.update({f"perception.{a}": int(b) for a, b in perceptions[v.detection].stats.items()})
        final_robot, final_human = est.belief(), h.belief()
        g = gospa(final_robot, step.true_state, c=1.0, p=2.0)
        frames_v = frames[v]
        res = VariantResult(v, frames_v, events[v], {"robot": final_robot, "human_inferred": final_human},
                            checkpoints[v], np.asarray(paths[v], float).reshape(-1, 3), timings[v], stats)
        res.stats["gospa_robot_x1000"] = int(round(1000 * g.total))
        out[v.name] = res
    sim_events = [e.to_dict() for e in stream.events]
    return EpisodeResult(
        config, out, {"true": step.true_state.copy(), "human_true": step.person_belief.copy()}, truth_cps,
        np.asarray(person_path, float), grid, sim_events,
        {"perception": t_perception, "metrics": t_metrics,
         "simulation_and_estimation": t_total - t_perception - t_metrics, "total": t_total},
        dict(stream.stats),
    )


def run_episode(config: RunConfig, estimator: str = "factor_graph", perception: str = "ground_truth",
                pose: str | None = None, trajectory: str = "astar",
                progress: Callable[[Iterable], Iterable] | None = None) -> EpisodeResult:
    """One estimator on one episode (``pose`` defaults to the ``perception`` back end)."""
    v = Variant(estimator, perception, perception if pose is None else pose, trajectory)
    return run_variants(config, [v], progress)


def run_comparison(config: RunConfig, perception: str = "ground_truth", pose: str | None = None,
                   trajectory: str = "astar", progress: Callable[[Iterable], Iterable] | None = None,
                   render_threads: int = 1, sim_process: bool = False) -> EpisodeResult:
    """Both estimators side by side on identical frames, observations and sightings (``render_threads`` and
    ``sim_process``: see :func:`run_variants`)."""
    pose = perception if pose is None else pose
    return run_variants(config, [Variant(e, perception, pose, trajectory) for e in ESTIMATORS], progress,
                        render_threads=render_threads, sim_process=sim_process)


# --------------------------------------------------------------------------------------------
# Sweeps and ablations
# --------------------------------------------------------------------------------------------
#: The default ablation axes; ``learned`` is a further value of both where its weights are on this machine
#: (``RunConfig.learned_models``; see make_perception).
ABLATION_DETECTION = ("ground_truth", "noise_model:paper_like")
ABLATION_POSE = ("ground_truth", "noise_model:paper_like")


def ablation_variants(
    detection: Sequence[str] = ABLATION_DETECTION,
    pose: Sequence[str] = ABLATION_POSE,
    trajectory: Sequence[str] = TRAJECTORY_MODES,
    estimators: Sequence[str] = ESTIMATORS,
) -> list[Variant]:
    """The paper's ablation structure: every detection × pose × trajectory combination, for each estimator."""
    return [Variant(e, d, p, tr) for d in detection for p in pose for tr in trajectory for e in estimators]


def _household_label(household: str) -> str:
    """A household's part of a run-folder name: a built-in's name, else the file stem and a hash of its
    absolute path (two files named ``house.json`` in different folders get different run folders)."""
    import hashlib

    from .sim.household import builtin_households

    if household in builtin_households():
        return household
    path = Path(household).expanduser().resolve()
    return f"{path.stem}-{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"


def make_jobs(
    base: RunConfig,
    variants: Sequence[Variant],
    seeds: Sequence[int],
    scenarios: Sequence[str] | None = None,
    households: Sequence[str] | None = None,
    out_dir: str | Path | None = None,
) -> list[dict]:
    """Sweep jobs (plain dicts) over scenario × household × seed; each job runs every variant on one episode.

    Each job has an ``id`` (unique per scenario, household path and seed: the name of its run folder
    under ``out_dir`` and of its row file) and a ``hash`` of what it computes (config and variants),
    by which a resumed sweep recognises a finished job.
    """
    from .io import config_hash

    check_perception(base, variants)
    jobs = []
    for sc in scenarios or [base.scenario]:
        for hh in households or [base.household]:
            for seed in seeds:
                cfg = replace(base, scenario=sc, household=hh, seed=int(seed))
                job = {"config": cfg.to_dict(), "variants": [asdict(v) for v in variants],
                       "id": f"{sc}__{_household_label(str(hh))}__seed{int(seed)}"}
                job["hash"] = config_hash({"config": job["config"], "variants": job["variants"]})
                if out_dir is not None:
                    job["out"] = str(Path(out_dir) / job["id"])
                jobs.append(job)
    ids = [j["id"] for j in jobs]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise ValidationError(f"the sweep lists the same job twice: {dup}")
    return jobs


def sweep_job(job: dict) -> dict:
    """Run one sweep job: plain data in, plain data out (the summary rows and timings).

    A job that fails returns its error (type, message and the traceback's last lines) instead of
    raising, so that one bad job does not lose a whole sweep; :func:`run_sweep` records it as a
    failed row.  Its run folder (``job["out"]``) replaces any earlier one of the same job.
    """
    import traceback

    base = {"id": job.get("id"), "hash": job.get("hash"), "config": job.get("config")}
    try:
        config = RunConfig.from_dict(job["config"])
        variants = [Variant(**v) for v in job["variants"]]
        result = run_variants(config, variants)
        if job.get("out"):
            result.save(job["out"], overwrite=True)
        return {**base, "status": "ok", "rows": result.summary(), "timings": result.timings, "error": None}
    except Exception as exc:  # noqa: BLE001 - a job's failure is data for the sweep, not the sweep's end
        tb = traceback.format_exc().strip().splitlines()[-6:]
        return {**base, "status": "failed", "rows": [], "timings": {}, "error": f"{type(exc).__name__}: {exc}",
                "traceback": tb}


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_sweep`: queued jobs were cancelled; ``rows``/``errors`` hold what finished."""

    def __init__(self, rows: list[dict], errors: list[str], pending: int) -> None:
        super().__init__(f"sweep interrupted with {pending} job(s) not finished")
        self.rows, self.errors, self.pending = rows, errors, pending


def _row_path(rows_dir: Path, job: dict) -> Path:
    return rows_dir / f"{job['id']}.json"


def finished_job(rows_dir: str | Path, job: dict) -> dict | None:
    """The saved record of ``job`` under ``rows_dir`` when it finished with the same hash (else None)."""
    from .io import read_json

    path = _row_path(Path(rows_dir), job)
    if not path.is_file():
        return None
    try:
        rec = read_json(path, "sweep row")
    except FormatError:
        return None
    if not isinstance(rec, dict) or rec.get("hash") != job.get("hash") or rec.get("status") != "ok":
        return None
    if job.get("out"):
        from .io import read_manifest

        try:
            read_manifest(job["out"], RESULT_KINDS, check_files=False)
        except FormatError:
            return None
    return rec


def run_sweep(
    jobs: Sequence[dict],
    scheduler: str | None = None,
    max_workers: int | None = None,
    progress: Callable[[Iterable], Iterable] | None = None,
    rows_dir: str | Path | None = None,
    force: bool = False,
    security: Any = None,
) -> tuple[list[dict], list[str]]:
    """Run sweep jobs locally (processes), serially (``max_workers=0``) or on a Dask cluster (``scheduler``).

    With ``rows_dir`` each job's record (its rows, or its error) is written to ``rows_dir/<id>.json``
    the moment it finishes, so nothing finished is lost, and jobs whose record is already there with
    the same hash (and, for jobs with a run folder, whose folder is complete) are not run again
    unless ``force``.  Ctrl-C cancels the queued jobs, waits briefly for the running ones and raises
    :class:`SweepInterrupted` carrying what finished.  ``security`` (a ``distributed.security.Security``)
    sets up TLS for a ``tls://`` scheduler.

    Returns
    -------
    rows : list of dict
        All summary rows (one per variant and episode), in job order.
    errors : list of str
        One line per failed job.
    """
    from .io import write_json_atomic
    from .sweep import map_jobs

    jobs = list(jobs)
    records: list[dict | None] = [None] * len(jobs)
    if rows_dir is not None:
        rows_dir = Path(rows_dir)
        rows_dir.mkdir(parents=True, exist_ok=True)
        if not force:
            records = [finished_job(rows_dir, j) for j in jobs]
    todo = [k for k, r in enumerate(records) if r is None]
    if len(todo) < len(jobs):
        logger.info("resuming: %d of %d jobs already finished", len(jobs) - len(todo), len(jobs))

    def on_result(k: int, rec: dict) -> None:
        records[todo[k]] = rec
        if rows_dir is not None:
            write_json_atomic(_row_path(rows_dir, jobs[todo[k]]), rec)

    def collect() -> tuple[list[dict], list[str]]:
        done = [r for r in records if r is not None]
        rows = [row for r in done for row in r["rows"]]
        errors = [f"{r.get('id') or r.get('config')}: {r['error']}" for r in done if r.get("error")]
        return rows, errors

    def on_error(k: int, exc: BaseException) -> dict:  # the worker itself died (out of memory, killed)
        job = jobs[todo[k]]
        return {"id": job.get("id"), "hash": job.get("hash"), "config": job.get("config"), "status": "failed",
                "rows": [], "timings": {}, "error": f"{type(exc).__name__}: {exc}"}

    try:
        map_jobs(sweep_job, [jobs[k] for k in todo], scheduler=scheduler, max_workers=max_workers,
                 progress=progress, on_result=on_result, on_error=on_error, security=security)
    except KeyboardInterrupt:
        rows, errors = collect()
        raise SweepInterrupted(rows, errors, sum(r is None for r in records)) from None
    return collect()


def save_rows(rows: Sequence[dict], directory: str | Path, name: str = "summary") -> list[Path]:
    """Save summary rows as CSV, Parquet and JSON under ``directory``; returns the paths."""
    import pandas as pd

    from .io import write_json_atomic, write_text_atomic

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(list(rows))
    paths = [d / f"{name}.csv", d / f"{name}.json"]
    write_text_atomic(paths[0], df.to_csv(index=False))
    write_json_atomic(paths[1], list(rows))
    try:
        import io

        buf = io.BytesIO()
        df.to_parquet(buf, index=False)
        tmp = d / f".{name}.parquet.tmp"
        tmp.write_bytes(buf.getvalue())
        tmp.replace(d / f"{name}.parquet")
        paths.append(d / f"{name}.parquet")
    except ImportError:  # pragma: no cover
        pass
    return paths


def load_rows(directory: str | Path, name: str = "summary"):
    """Summary rows saved by :func:`save_rows`, as a pandas DataFrame."""
    import pandas as pd

    d = Path(directory)
    for suffix, read in (("parquet", pd.read_parquet), ("csv", pd.read_csv)):
        path = d / f"{name}.{suffix}"
        if path.exists():
            try:
                return read(path)
            except Exception as exc:  # noqa: BLE001 - pyarrow/pandas raise many types for a corrupt file
                msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise FormatError(f"{path} cannot be read ({type(exc).__name__}: {msg})") from None
    raise FormatError(f"{d} holds no {name}.parquet or {name}.csv (was it written by a tmm_prob sweep?)")
