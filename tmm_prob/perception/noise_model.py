"""The noise-model back end: ground truth plus the failure modes of a real detector, each a parameter.

Per frame, :class:`NoiseModelPerception` (seeded, reproducible):

1. corrupts the depth image: Gaussian noise ``sigma_z = a + b z²`` per pixel
   and pixel drop-outs (no return);
2. for every labelled instance with at least ``min_pixels`` pixels, detects
   it with probability ``p(A) = detect_prob_max / (1 + (detect_area50_px /
   A)^(1 / detect_area_log_width))`` (a logistic in ``ln A``: small and
   heavily occluded objects are missed more often), grows its mask by
   ``mask_dilate_px`` (segmenter bleed onto the background, which the
   projection's outlier rejection must remove), locates it through the
   ordinary mask + depth -> 3-D pipeline on the noisy depth, and relabels it
   to another class of its confusion group with probability
   ``confusion_prob``;
3. adds ``Poisson(false_positives_per_frame)`` spurious detections of real
   classes on visible surfaces (a disc of random radius on a random valid
   depth pixel, restricted to the surface around it), located the same way;
4. detects the person with probability ``person_detect_prob``, drops each
   visible keypoint with probability ``keypoint_drop_prob``, adds 2-D
   keypoint noise ``keypoint_sigma_px`` and lifts them with the noisy depth.

Scores are Beta-distributed with means ``tp_score_mean`` (true detections)
and ``fp_score_mean`` (false positives).  What was drawn in the last frame is
kept in :attr:`NoiseModelPerception.last_report` (for tests and diagnostics).

Presets (:meth:`NoiseModelParams.preset`), for 320 x 240 images at 10 frames per second (the
rates are per frame; ``docs/noise_presets.md`` tabulates them with their sources and the
measurements behind ``paper_like``):

``clean``
    Ground truth through the same code path: no misses, no false
    positives, no confusion, exact depth and keypoints.
``paper_like``
    Noise fitted to the regime the paper measured with OWLv2 (threshold 0.4)
    + SAM2 on a Kinect-class sensor, for Algorithm 1: 90 % recall on large objects,
    half of that at 150 pixels; 0.006 false positives per frame (one every
    ~17 s); 1 % confusion inside groups of look-alike classes; Kinect depth
    noise (Nguyen et al. 2012: 1.5 mm + 1.9 mm/m² z², 9 mm at 2 m); 2 % depth
    drop-outs; 1-pixel mask bleed; 3-pixel keypoint noise, 10 % of keypoints
    lost; 95 % person recall.  The false-positive and confusion rates are
    fitted on training seeds 0-9 to the paper's numbers for Algorithm 1
    (``python experiments/noise_sweep.py calibrate``): on StaticWalkthrough
    (30 s) its robot map stays within the paper's static walk-through floor
    (< 0.25 m per object with the paper's stack, 0.15 m with ground-truth
    perception) -- 0.11 m over the episode and 0.19 m at the end, mean over the
    seeds -- and on ParentsAreOut (60 s) its inference error is of the order of
    the paper's Table I: 0.46 m per object against 0.344-0.378 m (0.33 m with
    ground-truth perception).  False positives dominate the static
    error (each drags an object of its class to a random surface until the
    object is seen again), confusion the ParentsAreOut one; misses hardly
    matter to Algorithm 1.
``cluttered``
    ``paper_like`` with fifty times the false positives (0.3 per frame, three
    a second) and ten times the confusion (10 %): a detector run at a low
    threshold in a cluttered home.  Algorithm 1's static walk-through map ends
    metres per object from the truth under it.
``hard``
    A stress test: 75 % recall, half of that at 400 pixels; one false
    positive per frame; 25 % confusion; twice the depth noise; 5 %
    drop-outs; 2-pixel mask bleed; 6-pixel keypoint noise, 20 % lost; 85 %
    person recall.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ValidationError
from ..observation import PERSON_CLASS, Frame, Observation, PersonSighting
from .base import PerceptionBase, annotation_pose, frame_pose_cov, valid_depth_mask
from .camera import range_sigma_m
from .ground_truth import InstanceRegion, instance_regions, person_mask_of
from .person import PersonParams, project_keypoints, sighting_from_keypoints
from .projection import ProjectionParams, observation_from_projection, project_mask

__all__ = [
    "NoiseModelParams",
    "NoiseModelPerception",
    "NoiseReport",
    "DetectionRecord",
    "DEFAULT_CONFUSION_GROUPS",
    "PRESETS",
    "NOISE_KNOBS",
    "noise_spec",
    "parse_noise_spec",
]

logger = logging.getLogger(__name__)

#: Groups of classes (simulator names) a detector confuses with one another; disjoint.
DEFAULT_CONFUSION_GROUPS: tuple[tuple[str, ...], ...] = (
    ("cutleryfork", "cutleryknife"),
    ("plate", "dishbowl"),
    ("mug", "waterglass", "wineglass"),
    ("apple", "peach", "plum"),
    ("lime", "bellpepper"),
    ("pot", "fryingpan"),
    ("toothbrush", "toothpaste"),
    ("chips", "crackers", "cereal"),
    ("candybar", "chocolatesyrup"),
    ("cupcake", "creamybuns", "pie"),
    ("book", "folder", "paper"),
    ("cellphone", "remotecontrol"),
    ("perfume", "hairproduct", "dishwashingliquid"),
    ("barsoap", "washingsponge"),
)

PRESETS = ("clean", "paper_like", "cluttered", "hard")

#: The detector failure modes a noise spec scales (:meth:`NoiseModelParams.scaled`); ``s`` scales all three.
NOISE_KNOBS = ("fp", "miss", "confusion")
_SPEC_KEYS = ("s", *NOISE_KNOBS)


@dataclass(frozen=True)
class NoiseModelParams:
    """Parameters of :class:`NoiseModelPerception` (see the module docstring for the model).

    The defaults are the ``paper_like`` preset.

    Attributes
    ----------
    detect_prob_max : float
        Detection probability of a large, fully visible object.
    detect_area50_px : float
        Mask area (pixels) at which the detection probability is half of ``detect_prob_max``;
        0 makes it independent of the area.
    detect_area_log_width : float
        Width of the logistic in ``ln(area)``; smaller is a sharper cut-off.
    false_positives_per_frame : float
        Mean of the Poisson number of spurious detections per frame.
    fp_radius_px : (float, float)
        Range of the radius (pixels) of a false positive's disc mask.
    fp_surface_tol_m : float
        A false positive's mask keeps the pixels within this depth (plus 3 assumed sigma_z)
        of its centre pixel, metres.
    fp_max_tries : int
        Centre pixels tried per false positive before it is given up (counted as
        ``false_positive_unplaced``).
    fp_classes : tuple of str
        Classes of false positives; empty = the object classes seen in the instance labels so far.
    confusion_groups : tuple of tuple of str
        Disjoint groups of look-alike classes.
    confusion_prob : float
        Probability that a detection of a grouped class is reported as another member
        of its group (uniformly chosen).
    confusion_pairs : tuple of (str, str, float)
        Explicit confusion-matrix entries ``(true, reported, probability)``; a true class
        with explicit entries uses only those (its group rule is off), e.g. an asymmetric
        ``("waterglass", "wineglass", 0.2)``.  Each row must sum to at most 1.
    depth_sigma_base_m, depth_sigma_quad_per_m : float
        Applied depth noise ``a + b z²`` (metres, 1/metre).
    depth_dropout_prob : float
        Probability that a pixel loses its depth return.
    mask_dilate_px : int
        Segmenter bleed: masks are dilated by this many pixels before projection.
    keypoint_sigma_px : float
        Applied 2-D keypoint noise, pixels (1-sigma per axis).
    keypoint_drop_prob : float
        Probability that a visible keypoint is not detected.
    person_detect_prob : float
        Probability that a visible person yields keypoints at all.
    tp_score_mean, fp_score_mean : float
        Means of the Beta-distributed scores of true and false detections (1.0 = always 1).
    score_concentration : float
        ``alpha + beta`` of those Beta distributions.
    min_pixels : int
        Instances with fewer true mask pixels are never detected.
    class_radius_m : mapping of str to float
        Typical object radius per class (prior) for the partial-view covariance term; the
        *reported* class's radius is used, as a real system would.
    projection : ProjectionParams
        What perception *assumes* when it builds covariances, and how it cleans masks
        (the presets erode by as many pixels as the masks bleed, so that dilation followed
        by erosion — a morphological closing — keeps thin parts such as a pan's handle);
        kept apart from the applied noise above so that a mis-specified model can be studied.
    person : PersonParams
        Keypoint lifting settings (assumed keypoint noise included).
    """

    detect_prob_max: float = 0.9
    detect_area50_px: float = 150.0
    detect_area_log_width: float = 0.5
    false_positives_per_frame: float = 0.006
    fp_radius_px: tuple[float, float] = (4.0, 12.0)
    fp_surface_tol_m: float = 0.05
    fp_max_tries: int = 5
    fp_classes: tuple[str, ...] = ()
    confusion_groups: tuple[tuple[str, ...], ...] = DEFAULT_CONFUSION_GROUPS
    confusion_prob: float = 0.01
    confusion_pairs: tuple[tuple[str, str, float], ...] = ()
    depth_sigma_base_m: float = 0.0015
    depth_sigma_quad_per_m: float = 0.0019
    depth_dropout_prob: float = 0.02
    mask_dilate_px: int = 1
    keypoint_sigma_px: float = 3.0
    keypoint_drop_prob: float = 0.1
    person_detect_prob: float = 0.95
    tp_score_mean: float = 0.85
    fp_score_mean: float = 0.55
    score_concentration: float = 20.0
    min_pixels: int = 30
    class_radius_m: dict = field(default_factory=dict)
    projection: ProjectionParams = field(default_factory=lambda: ProjectionParams(erode_px=1))
    person: PersonParams = field(default_factory=lambda: PersonParams(keypoint_sigma_px=3.0))

    def __post_init__(self) -> None:
        for name in ("detect_prob_max", "confusion_prob", "depth_dropout_prob", "keypoint_drop_prob",
                     "person_detect_prob", "tp_score_mean", "fp_score_mean"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValidationError(f"{name} must be in [0, 1], got {value!r}")
        for name in ("detect_area50_px", "false_positives_per_frame", "fp_surface_tol_m", "depth_sigma_base_m",
                     "depth_sigma_quad_per_m", "keypoint_sigma_px"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValidationError(f"{name} must be finite and >= 0, got {value!r}")
        for name in ("detect_area_log_width", "score_concentration"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValidationError(f"{name} must be finite and > 0, got {value!r}")
        lo, hi = self.fp_radius_px
        if not 0.0 < lo <= hi:
            raise ValidationError(f"fp_radius_px must be (min, max) with 0 < min <= max, got {self.fp_radius_px!r}")
        if self.fp_max_tries < 1:
            raise ValidationError(f"fp_max_tries must be >= 1, got {self.fp_max_tries!r}")
        if self.mask_dilate_px < 0 or self.min_pixels < 1:
            raise ValidationError(
                f"mask_dilate_px must be >= 0 and min_pixels >= 1, got {self.mask_dilate_px!r}, {self.min_pixels!r}"
            )
        groups = tuple(tuple(str(c) for c in g) for g in self.confusion_groups)
        seen: set[str] = set()
        for g in groups:
            if len(g) < 2 or len(set(g)) != len(g):
                raise ValidationError(f"confusion_groups entries must hold >= 2 distinct classes, got {g!r}")
            if seen & set(g):
                raise ValidationError(f"confusion_groups must be disjoint; {sorted(seen & set(g))} appear twice")
            seen |= set(g)
        object.__setattr__(self, "confusion_groups", groups)
        pairs = tuple((str(a), str(b), float(q)) for a, b, q in self.confusion_pairs)
        rows: dict[str, float] = {}
        for a, b, q in pairs:
            if a == b or not 0.0 <= q <= 1.0:
                raise ValidationError(
                    f"confusion_pairs entries must be (true, other class, probability in [0, 1]), got {(a, b, q)!r}"
                )
            rows[a] = rows.get(a, 0.0) + q
        for a, total in rows.items():
            if total > 1.0 + 1e-12:
                raise ValidationError(f"confusion_pairs for true class {a!r} sum to {total!r} > 1")
        object.__setattr__(self, "confusion_pairs", pairs)
        object.__setattr__(self, "fp_classes", tuple(str(c) for c in self.fp_classes))

    @classmethod
    def preset(cls, name: str, **overrides) -> NoiseModelParams:
        """One of :data:`PRESETS` (``clean``, ``paper_like``, ``cluttered``, ``hard``), with optional field overrides."""
        if name == "clean":
            base = cls(
                detect_prob_max=1.0, detect_area50_px=0.0, false_positives_per_frame=0.0, confusion_prob=0.0,
                depth_sigma_base_m=0.0, depth_sigma_quad_per_m=0.0, depth_dropout_prob=0.0, mask_dilate_px=0,
                keypoint_sigma_px=0.0, keypoint_drop_prob=0.0, person_detect_prob=1.0,
                tp_score_mean=1.0, fp_score_mean=0.5,
                projection=ProjectionParams(erode_px=0), person=PersonParams(),
            )
        elif name == "paper_like":  # the defaults; FP and confusion fitted on seeds 0-9 (experiments/noise_sweep.py)
            base = cls()
        elif name == "cluttered":
            base = cls(false_positives_per_frame=0.3, confusion_prob=0.1)
        elif name == "hard":
            base = cls(
                detect_prob_max=0.75, detect_area50_px=400.0, detect_area_log_width=0.6,
                false_positives_per_frame=1.0, confusion_prob=0.25,
                depth_sigma_base_m=0.003, depth_sigma_quad_per_m=0.0038, depth_dropout_prob=0.05,
                mask_dilate_px=2, keypoint_sigma_px=6.0, keypoint_drop_prob=0.2, person_detect_prob=0.85,
                tp_score_mean=0.75, fp_score_mean=0.55,
                projection=ProjectionParams(erode_px=2, depth_sigma_base_m=0.003, depth_sigma_quad_per_m=0.0038),
                person=PersonParams(keypoint_sigma_px=6.0, depth_sigma_base_m=0.003, depth_sigma_quad_per_m=0.0038),
            )
        else:
            raise ValidationError(f"preset must be one of {PRESETS}, got {name!r}")
        return replace(base, **overrides) if overrides else base

    @classmethod
    def from_spec(cls, spec: str) -> NoiseModelParams:
        """The parameters a noise spec names: a preset, optionally with its failure rates scaled.

        ``spec`` is ``PRESET`` or ``PRESET@KEY=SCALE[,KEY=SCALE...]`` with ``KEY`` one of ``s`` (all
        three failure modes together), ``fp``, ``miss`` or ``confusion`` (see :meth:`scaled`), e.g.
        ``paper_like@s=2`` or ``paper_like@fp=4``.

        Raises
        ------
        ValidationError
            An unknown preset or key, a malformed or negative scale.
        """
        preset, scales = parse_noise_spec(spec)
        base = cls.preset(preset)
        return base.scaled(**scales) if scales else base

    def scaled(self, s: float = 1.0, fp: float = 1.0, miss: float = 1.0, confusion: float = 1.0) -> NoiseModelParams:
        """These parameters with the detector's failure rates multiplied (0 = none, 1 = unchanged).

        Each failure mode is scaled by ``s`` times its own factor:

        * false positives: ``false_positives_per_frame`` times the factor;
        * misses: the miss probability of a large object, ``1 - detect_prob_max``, and the area at
          which the recall halves, ``detect_area50_px``, times the factor (at 0 every object with
          ``min_pixels`` pixels is detected; the recall is clipped at 0);
        * confusion: ``confusion_prob`` and the explicit ``confusion_pairs`` times the factor
          (a row whose total would pass 1 is rescaled to 1).

        Depth, mask, keypoint and person-detection noise are the sensor's and stay as they are.
        """
        k = {}
        for name, value in (("s", s), ("fp", fp), ("miss", miss), ("confusion", confusion)):
            value = float(value)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValidationError(f"scale {name} must be finite and >= 0, got {value!r}")
            k[name] = value
        f_fp, f_miss, f_conf = (k["s"] * k[n] for n in NOISE_KNOBS)
        rows: dict[str, float] = {}
        for a, _, q in self.confusion_pairs:
            rows[a] = rows.get(a, 0.0) + q * f_conf
        pairs = tuple((a, b, q * f_conf / max(rows[a], 1.0)) for a, b, q in self.confusion_pairs)
        return replace(
            self,
            false_positives_per_frame=self.false_positives_per_frame * f_fp,
            detect_prob_max=float(np.clip(1.0 - f_miss * (1.0 - self.detect_prob_max), 0.0, 1.0)),
            detect_area50_px=self.detect_area50_px * f_miss,
            confusion_prob=min(self.confusion_prob * f_conf, 1.0),
            confusion_pairs=pairs,
        )

    def detection_probability(self, area_px: np.ndarray | float) -> np.ndarray:
        """Detection probability of an instance with ``area_px`` visible mask pixels."""
        a = np.asarray(area_px, dtype=float)
        if self.detect_area50_px <= 0.0:
            return np.full_like(a, self.detect_prob_max)
        with np.errstate(divide="ignore", over="ignore"):
            ratio = (self.detect_area50_px / np.maximum(a, 1e-12)) ** (1.0 / self.detect_area_log_width)
        return self.detect_prob_max / (1.0 + ratio)

    def group_of(self, cls: str) -> tuple[str, ...] | None:
        """The confusion group holding ``cls``, or None."""
        for g in self.confusion_groups:
            if cls in g:
                return g
        return None

    def confusion_row(self, cls: str) -> tuple[list[str], np.ndarray]:
        """The classes a detection of true class ``cls`` may be reported as instead, and their probabilities."""
        explicit = [(b, q) for a, b, q in self.confusion_pairs if a == cls]
        if explicit:
            return [b for b, _ in explicit], np.array([q for _, q in explicit])
        group = self.group_of(cls)
        if group is None or self.confusion_prob <= 0.0:
            return [], np.zeros(0)
        others = [c for c in group if c != cls]
        return others, np.full(len(others), self.confusion_prob / len(others))

    def confusion_matrix(self, classes: list[str]) -> np.ndarray:
        """Matrix ``P[i, j]`` = probability that true class ``classes[i]`` is reported as ``classes[j]``.

        Confusions into classes not in ``classes`` still take their share of the
        probability (so a row may sum to less than one over ``classes``).
        """
        index = {c: i for i, c in enumerate(classes)}
        P = np.zeros((len(classes), len(classes)))
        for c, i in index.items():
            others, probs = self.confusion_row(c)
            P[i, i] = 1.0 - float(probs.sum())
            for other, q in zip(others, probs):
                if other in index:
                    P[i, index[other]] += q
        return P


def parse_noise_spec(spec: str) -> tuple[str, dict[str, float]]:
    """``(preset, scales)`` of a noise spec ``PRESET[@KEY=SCALE,...]`` (see :meth:`NoiseModelParams.from_spec`).

    Raises
    ------
    ValidationError
        Not a string, an unknown preset or key, a key given twice, a scale that is not a finite number >= 0.
    """
    if not isinstance(spec, str):
        raise ValidationError(f"noise spec must be a string like 'paper_like@s=2', got {type(spec).__name__}")
    preset, sep, rest = spec.partition("@")
    if preset not in PRESETS:
        raise ValidationError(f"noise spec {spec!r}: preset must be one of {PRESETS}, got {preset!r}")
    scales: dict[str, float] = {}
    if not sep:
        return preset, scales
    for item in rest.split(","):
        key, eq, value = item.partition("=")
        if not eq or key not in _SPEC_KEYS:
            raise ValidationError(f"noise spec {spec!r}: each scale must be KEY=NUMBER with KEY one of {_SPEC_KEYS}, "
                                  f"got {item!r}")
        if key in scales:
            raise ValidationError(f"noise spec {spec!r}: {key} given twice")
        try:
            x = float(value)
        except ValueError:
            x = float("nan")
        if not (np.isfinite(x) and x >= 0.0):
            raise ValidationError(f"noise spec {spec!r}: scale {key} must be a finite number >= 0, got {value!r}")
        scales[key] = x
    return preset, scales


def noise_spec(preset: str = "paper_like", **scales: float) -> str:
    """The canonical noise spec of ``preset`` with ``scales`` (keys ``s``, ``fp``, ``miss``, ``confusion``).

    Scales of 1 are left out, so ``noise_spec("paper_like", s=1) == "paper_like"``; the result parses
    back with :func:`parse_noise_spec` to the same preset and scales.
    """
    unknown = set(scales) - set(_SPEC_KEYS)
    if unknown:
        raise ValidationError(f"noise_spec scales must be among {_SPEC_KEYS}, got {sorted(unknown)}")
    parts = [f"{k}={float(scales[k]):g}" for k in _SPEC_KEYS if k in scales and float(scales[k]) != 1.0]
    spec = preset + ("@" + ",".join(parts) if parts else "")
    parse_noise_spec(spec)  # validates preset and values
    return spec


@dataclass
class DetectionRecord:
    """What the noise model drew for one detection candidate (a true instance).

    Attributes
    ----------
    object_id, true_cls : str
    area_px : int
        True mask pixels.
    p_detect : float
        Detection probability used.
    detected : bool
        Whether the detection was drawn (it may still fail to project).
    reported_cls : str or None
        Class reported (None when missed or not projected).
    """

    object_id: str
    true_cls: str
    area_px: int
    p_detect: float
    detected: bool
    reported_cls: str | None


@dataclass
class NoiseReport:
    """What the noise model drew in the last frame."""

    candidates: list[DetectionRecord] = field(default_factory=list)
    false_positives_drawn: int = 0
    false_positives: int = 0
    person_candidate: bool = False
    person_detected: bool = False


def _beta_score(rng: np.random.Generator, mean: float, concentration: float) -> float:
    if mean >= 1.0 or mean <= 0.0:
        return float(mean)
    return float(rng.beta(mean * concentration, (1.0 - mean) * concentration))


class NoiseModelPerception(PerceptionBase):
    """Ground truth plus misses, false positives, class confusion, depth and keypoint noise.

    Parameters
    ----------
    params : NoiseModelParams or str, optional
        Parameters, a preset name or a noise spec (:meth:`NoiseModelParams.from_spec`; default ``paper_like``).
    rng : numpy.random.Generator or int, optional
        Source of randomness (a seed is turned into ``default_rng(seed)``); the same
        seed and the same frames give the same output.

    Attributes
    ----------
    stats : PerceptionStats
        Also counts ``missed_detection``, ``false_positive``, ``false_positive_unplaced``,
        ``class_confused``, ``person_missed``.
    last_report : NoiseReport
        The draws of the last frame.
    """

    def __init__(self, params: NoiseModelParams | str | None = None, rng: np.random.Generator | int | None = None):
        super().__init__()
        if params is None:
            params = NoiseModelParams.preset("paper_like")
        elif isinstance(params, str):
            params = NoiseModelParams.from_spec(params)
        elif not isinstance(params, NoiseModelParams):
            raise ValidationError(f"params must be a NoiseModelParams or a preset name, got {type(params).__name__}")
        self.params = params
        if rng is None:
            raise ValidationError("rng must be a numpy.random.Generator or an int seed, got None")
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(int(rng))
        self._seen_classes: set[str] = set()
        self.last_report = NoiseReport()

    # -- depth -----------------------------------------------------------------
    def noisy_depth(self, depth: np.ndarray) -> np.ndarray:
        """The depth image with the model's noise and drop-outs applied (float32, 0 = no return)."""
        p = self.params
        d = np.asarray(depth, dtype=np.float32).copy()
        valid = valid_depth_mask(d)
        d[~valid] = 0.0
        if p.depth_sigma_base_m > 0 or p.depth_sigma_quad_per_m > 0:
            z = d[valid]
            sigma = range_sigma_m(z, p.depth_sigma_base_m, p.depth_sigma_quad_per_m).astype(np.float32)
            d[valid] = np.maximum(z + self.rng.standard_normal(z.shape, dtype=np.float32) * sigma, 0.0)
        if p.depth_dropout_prob > 0:
            d[self.rng.random(d.shape, dtype=np.float32) < p.depth_dropout_prob] = 0.0
        return d

    # -- frame -----------------------------------------------------------------
    def _perceive_frame(self, frame: Frame) -> tuple[list[Observation], list[PersonSighting]]:
        p = self.params
        report = NoiseReport()
        self.last_report = report
        cam = frame.camera
        T = np.asarray(frame.T_world_cam, dtype=float)
        pose_cov = frame_pose_cov(frame)
        true_depth = np.asarray(frame.depth)
        depth = self.noisy_depth(true_depth)
        regions = [] if frame.instance is None else instance_regions(frame.instance, frame.instance_labels, self.stats)
        if frame.instance_labels:
            self._seen_classes.update(str(c) for _, c in frame.instance_labels.values() if c != PERSON_CLASS)
        observations: list[Observation] = []
        for region in regions:
            if region.cls == PERSON_CLASS:
                continue
            if region.area_px < p.min_pixels:
                self.stats["object_too_few_pixels"] += 1
                continue
            p_det = float(p.detection_probability(region.area_px))
            detected = bool(self.rng.random() < p_det)
            record = DetectionRecord(region.object_id, region.cls, region.area_px, p_det, detected, None)
            report.candidates.append(record)
            if not detected:
                self.stats["missed_detection"] += 1
                continue
            cls = self._confuse(region.cls)
            window, mask = self._dilate(region, cam.height, cam.width)
            proj = project_mask(depth, mask, cam, p.projection, window, self.stats, p.class_radius_m.get(cls))
            if proj is None:
                continue
            record.reported_cls = cls
            score = _beta_score(self.rng, p.tp_score_mean, p.score_concentration)
            observations.append(observation_from_projection(proj, cls, T, pose_cov, frame.t, score, region.object_id))
        observations.extend(self._false_positives(frame, depth, regions, T, pose_cov, report))
        sightings = self._person(frame, true_depth, depth, regions, T, pose_cov, report)
        return observations, sightings

    def _confuse(self, cls: str) -> str:
        others, probs = self.params.confusion_row(cls)
        if not others:
            return cls
        k = int(np.searchsorted(np.cumsum(probs), self.rng.random(), side="right"))
        if k >= len(others):
            return cls
        self.stats["class_confused"] += 1
        return others[k]

    def _dilate(self, region: InstanceRegion, H: int, W: int) -> tuple[tuple[slice, slice], np.ndarray]:
        n = self.params.mask_dilate_px
        if n <= 0:
            return region.window, region.mask
        from scipy import ndimage

        rows, cols = region.window
        r0, r1 = max(rows.start - n, 0), min(rows.stop + n, H)
        c0, c1 = max(cols.start - n, 0), min(cols.stop + n, W)
        big = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        big[rows.start - r0:rows.stop - r0, cols.start - c0:cols.stop - c0] = region.mask
        return (slice(r0, r1), slice(c0, c1)), ndimage.binary_dilation(big, iterations=n)

    def _false_positives(self, frame, depth, regions, T, pose_cov, report: NoiseReport) -> list[Observation]:
        p = self.params
        if p.false_positives_per_frame <= 0.0:
            return []
        n = int(self.rng.poisson(p.false_positives_per_frame))
        report.false_positives_drawn = n
        if n == 0:
            return []
        classes = sorted(p.fp_classes) if p.fp_classes else sorted(self._seen_classes)
        if not classes:
            self.stats["false_positive_unplaced"] += n
            return []
        cam = frame.camera
        H, W = cam.height, cam.width
        usable = valid_depth_mask(depth, p.projection.min_depth_m, p.projection.max_depth_m)
        pm = person_mask_of(frame, regions)
        if pm is not None:
            usable &= ~pm
        flat = np.flatnonzero(usable)
        out = []
        for _ in range(n):
            cls = classes[int(self.rng.integers(len(classes)))]
            proj = None
            for _ in range(p.fp_max_tries if flat.size else 0):
                k = int(flat[self.rng.integers(flat.size)])
                row, col = divmod(k, W)
                radius = float(self.rng.uniform(*p.fp_radius_px))
                ri = int(np.ceil(radius))
                rs = slice(max(row - ri, 0), min(row + ri + 1, H))
                cs = slice(max(col - ri, 0), min(col + ri + 1, W))
                vv, uu = np.mgrid[rs, cs]
                disc = (vv - row) ** 2 + (uu - col) ** 2 <= radius**2
                tol = p.fp_surface_tol_m + 3.0 * float(p.projection.depth_sigma(depth[row, col]))
                mask = disc & usable[rs, cs] & (np.abs(depth[rs, cs] - depth[row, col]) <= tol)
                proj = project_mask(depth, mask, cam, p.projection, (rs, cs), None, p.class_radius_m.get(cls))
                if proj is not None:
                    break
            if proj is None:
                self.stats["false_positive_unplaced"] += 1
                continue
            score = _beta_score(self.rng, p.fp_score_mean, p.score_concentration)
            out.append(observation_from_projection(proj, cls, T, pose_cov, frame.t, score, None))
            self.stats["false_positive"] += 1
        report.false_positives = len(out)
        return out

    def _person(self, frame, true_depth, depth, regions, T, pose_cov, report: NoiseReport) -> list[PersonSighting]:
        p = self.params
        if frame.person_keypoints is None:
            return []
        kp = np.asarray(frame.person_keypoints, dtype=float)
        if kp.shape != (17, 3):
            self.stats["person_bad_keypoints"] += 1
            return []
        uv, visible = project_keypoints(
            kp, frame.camera, annotation_pose(frame), true_depth, p.person.occlusion_tolerances()
        )
        if not np.any(visible):
            return []
        report.person_candidate = True
        if self.rng.random() >= p.person_detect_prob:
            self.stats["person_missed"] += 1
            return []
        report.person_detected = True
        keep = visible & (self.rng.random(17) >= p.keypoint_drop_prob)
        if p.keypoint_sigma_px > 0:
            uv = uv + self.rng.normal(0.0, p.keypoint_sigma_px, uv.shape)
        keep &= frame.camera.in_image(uv)
        s = sighting_from_keypoints(
            uv, keep, depth, frame.camera, T, pose_cov, frame.t, p.person, person_mask_of(frame, regions),
            _beta_score(self.rng, p.tp_score_mean, p.score_concentration), self.stats,
        )
        return [] if s is None else [s]
