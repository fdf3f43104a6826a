"""The robot estimator: a GTSAM factor graph with per-class association, relocation and negative information.

Model (DESIGN section 4)
------------------------
* **Variables.**  A ``Point3`` landmark ``q`` per object *segment* (a
  segment ends when the object is judged relocated; the object id persists
  across segments — object permanence) and a ``Pose3`` camera pose per frame
  that carries camera observations, with a prior from the localiser's
  covariance (``Observation.pose_cov``, GTSAM tangent order).
* **Factors.**  A camera observation becomes a ``BearingRangeFactor3D``
  between the frame's pose and the landmark; its noise is diagonal in
  (bearing, bearing, range) with ``bearing_sigma_rad`` and
  ``range_sigma_m + range_sigma_per_m2 * r²`` (depth sensors degrade with r²),
  never below what the detection's own camera-frame covariance says along
  and across the ray (``use_observation_covariance``).  A *world*
  observation (mean, covariance only — the human-belief inference feeds
  these) becomes a unary ``PriorFactorPoint3`` on the landmark.  Landmarks
  get priors from ``β_initial``.
* **Observation bias.**  A detection measures the centroid of the object's
  *visible* surface, which is off the object's centre by a fraction of its
  size, and that offset does not average out over frames taken from similar
  viewpoints.  Each segment therefore has a bias ``b ~ N(0, B)``,
  ``B = observation_bias_sigma_m² I``: the graph variable is
  ``q = p + b`` with prior ``N(m0, Σ0 + B)``, and the reported object
  position ``p`` follows from the Gaussian conditional ``p | q``
  (``K = Σ0 (Σ0 + B)⁻¹``; mean ``m0 + K (μq - m0)``, covariance
  ``Σ0 - K Σ0 + K P_q Kᵀ``).  With ``B = 0`` this is the identity; in any
  case the covariance of ``p`` never shrinks below ``(Σ0⁻¹ + B⁻¹)⁻¹``.
  World observations measure ``q`` as well (set ``B = 0`` for them, as the
  human estimator does).
* **Association, per class.**  Each detection (world-frame mean with its
  propagated covariance ``R``) is compared with every object of its class
  through the object's cached marginal ``(μq, P_q)``.  Costs are negative
  log-likelihood ratios against "object not detected", so the three
  explanations compete on one scale:

  - match: ``-log(p_e P_D N(z; μq, P_q + R)) + log L_miss``, gated by
    ``d² <= χ²₃(gate_probability)``;
  - relocation (the object moved there): ``-log((1 - p_e) P_D / V) + log L_miss``
    with ``V = relocation_volume_m3``: cheap only when the object's
    persistence ``p_e`` is low — a missing object is the first candidate for
    a far detection of its class;
  - false positive: ``-log(false_positive_density_per_m3)``;

  with ``L_miss = p_e (1 - P_D) + (1 - p_e)``.  The augmented matrix is solved
  by :func:`tmm_prob.association.gated_assignment` (Hungarian).  A relocation
  starts a new segment: a new landmark key with a broad prior
  (``relocation_sigma_m``) at the detection; the old segment is frozen.
  A detection lying on a tracked object of another class (a likely
  misclassification by the detector) may match but never relocate.
* **Negative information.**  Objects not explained by any detection whose
  estimate projects inside the image (``image_margin_px``), within
  ``[min_range_m, sensor.max_range_m]``, and is not occluded (at least
  ``min_unoccluded_fraction`` of the depth pixels around its pixel are valid
  and not nearer than its predicted depth minus ``occlusion_margin_m`` and
  two sigmas of its own uncertainty along the ray)
  are treated as missed detections by the persistence filter
  (:mod:`tmm_prob.estimators.persistence`, Rosen et al. 2016) with the
  detector recall ``P_D`` at the object's expected image area as the likelihood.  Below ``missing_threshold`` the
  object's status becomes ``missing`` and its reported covariance is inflated
  by ``missing_sigma_m²`` (isotropic).  A later detection at its old place
  matches it again (with its uninflated marginal); one elsewhere relocates it.
  An object is only expected to be detected when its predicted image area
  (learned per object from its detections' pixel counts) is at least
  ``min_expected_pixels``.
* **Re-resolution after the fact.**  If the new place was seen *before* the
  old place was found empty, the detections there were false positives at
  the time.  Recent false positives are remembered per class
  (``retro_memory_s``); when an object becomes missing, a cluster of at
  least ``retro_min_support`` mutually consistent ones outside the gates of
  the other instances becomes its new segment (unary factors with their
  world covariances).

Bounded cost: windowed incremental smoothing
--------------------------------------------
One ``gtsam.ISAM2`` instance holds a *window*: the poses of at most
``window_frames`` frames, the landmarks those frames observed, and their
factors.  A landmark enters the window on its first observation in the
window with a Gaussian prior equal to its last marginal (initially the
``β_initial`` prior); landmarks not observed in the window are not in the
graph at all — they are kept as that Gaussian.  When the window is full
(or holds ``max_window_factors`` factors) every landmark in it is
marginalised — its marginal ``(μq, P_q)`` is read from ISAM2 and stored —
the poses are dropped, and a fresh ISAM2 starts.  Within a window the poses
are smoothed jointly with the landmarks (the localiser prior and the
observations of well-known landmarks refine each pose, which refines the
new observations); across windows the landmarks carry all their
information as their marginals.  What is lost at a window boundary is the
cross-correlation between landmarks (induced by shared poses), which is
small with an absolute localiser.  The factor count, the number of
variables and the per-frame cost are therefore bounded by the window, not
by the length of the run (ISAM2 is reported to crash past ~50k factors; a
graph that only grows is not an option).

Marginal cache: ``(μq, P_q)`` of every object is cached with the version of
the window it was computed in; a landmark in the current window is stale
after any ISAM2 update and is re-queried only when needed — as an
association candidate that passes a coarse gate on its stale value, by
:meth:`FactorGraphEstimator.belief`, :meth:`~FactorGraphEstimator.covariance`
or when its window closes.  Objects not in the window are never queried.
Negative information uses cached means only.

References
----------
Kolb et al., the paper this project extends (Algorithm 1 is the baseline).
M. Kaess et al., "iSAM2: Incremental smoothing and mapping using the Bayes tree", IJRR 2012.
D. M. Rosen et al., "Towards Lifelong Feature-Based Mapping in Semi-Static Environments", ICRA 2016.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import gtsam
import numpy as np
from .._chi2 import chi2_ppf

from ..association import gated_assignment
from ..belief import BeliefState, ObjectBelief
from ..errors import InputTypeError, NotInitializedError, ValidationError
from ..observation import Observation, SensorView
from .base import (
    EstimatorStats,
    UpdateResult,
    is_finite_point,
    is_rigid_transform,
    is_usable_covariance,
    is_usable_sensor_view,
    is_valid_point_count,
    screen_observations,
)
from .keys import KeyAllocator
from .persistence import detection_update, miss_update, survival_predict

__all__ = ["FactorGraphEstimator", "FactorGraphParams"]

logger = logging.getLogger(__name__)

_LOG_2PI = math.log(2.0 * math.pi)

#: From this many stale landmarks on, one joint marginal query replaces the single ones.
_JOINT_QUERY_MIN = 8

_EYE3 = np.eye(3)


@dataclass(frozen=True)
class FactorGraphParams:
    """Parameters of :class:`FactorGraphEstimator` (see the module docstring for the model).

    Attributes
    ----------
    initial_sigma_m : float
        1-sigma of the ``β_initial`` prior for objects given without a covariance, metres (0.05).
    bearing_sigma_rad : float
        Bearing noise of a camera observation, radians (0.01).
    range_sigma_m : float
        Range noise at zero range, metres (0.02).
    range_sigma_per_m2 : float
        Growth of the range noise with the squared range: ``σ_r = range_sigma_m + range_sigma_per_m2 r²``,
        1/metre (0.005).
    use_observation_covariance : bool
        Never use less bearing/range noise than the detection's own ``cov_cam`` implies (True).
    pose_sigma_rad, pose_sigma_m : float
        Localiser prior used when an observation has no ``pose_cov``: rotation (rad) and translation (m)
        1-sigma (0.01, 0.02).
    observation_bias_sigma_m : float
        1-sigma of the per-segment offset between the observed centroid and the object's position,
        metres (0.05: the simulator's ground-truth perception places the visible surface's centroid
        about 6 cm in front of the object's centre, with about 5 cm lateral error); 0 disables it.
    huber_k : float or None
        Huber threshold (in sigmas) of a robust bearing-range noise model; None = Gaussian (default).
    gate_probability : float
        Chi-square (3 dof) gate of a match (0.9999: d² <= 21.1).
    coarse_gate_factor : float
        A candidate whose stale marginal gives ``d² > coarse_gate_factor × gate`` is not re-queried (4).
    detection_probability : float
        Detector recall ``P_D`` = 1 - ``P_M`` of a large, fully visible object (0.9); used in the
        association costs.
    detection_area50_px, detection_area_log_width : float
        Recall of an object expected to cover ``a`` pixels, used by the negative information:
        ``detection_probability / (1 + exp(-(ln a - ln detection_area50_px) / detection_area_log_width))``
        (150 px, 0.5: the recall curve of the ``paper_like`` perception); ``detection_area50_px = 0``
        makes it constant.
    false_alarm_probability : float
        ``P_F`` of the persistence filter: a detection explained by an object that is gone (0.01).
    false_positive_density_per_m3 : float
        Clutter density of false positives per class and frame, 1/m³ (1e-3).
    relocation_volume_m3 : float
        Volume a relocated object could be anywhere in (its density is 1/V), m³ (200).
    min_moved_probability : float
        Floor of ``1 - p_e`` in the relocation cost (1e-3); raise it to make relocation cheaper
        regardless of negative information (e.g. for world observations of a person's view).
    other_class_radius_m : float
        A detection within this distance (and the gate) of a tracked object of *another* class is
        treated as a possible misclassification of that object: it may match but never relocate (0.5).
    initial_existence : float
        Persistence probability of every object at ``initialize`` and of a new segment (0.99).
    min_existence : float
        Floor of the persistence probability (1e-4): a long run of (possibly mistaken) negative
        information never makes a re-detection at the old place cheaper to explain otherwise.
    survival_rate_per_s : float
        Rate of the exponential survival prior of the persistence filter, 1/second (1e-4).
    missing_threshold : float
        Persistence probability below which an object is ``missing`` (0.2).
    missing_sigma_m : float
        Isotropic inflation (1-sigma, metres) of a missing object's reported covariance (1.0).
    relocation_sigma_m : float
        1-sigma of the broad prior of a new segment at the detection, metres (1.0).
    min_range_m : float
        Detections and expected detections closer than this are ignored, metres (0.1).
    image_margin_px : float
        An object must project this far inside the image to count as a missed detection (4).
    occlusion_margin_m : float
        Depth tolerance of the occlusion test, metres (0.15).
    depth_patch_px : int
        Half-size of the depth patch read around an expected object's pixel (2: a 5x5 patch).
    min_unoccluded_fraction : float
        Fraction of the patch's pixels that must have a valid depth not nearer than the object
        (minus the tolerance) for the object to count as unoccluded (0.8).
    max_negative_sigma_m : float
        Objects whose largest 1-sigma exceeds this get no negative information (0.5 m).
    min_expected_pixels : float
        An object is expected to be detected only if its predicted image area is at least this many
        pixels (30: the smallest blob a detector fires on) — far or small objects get no negative
        information; above it the recall follows ``detection_area50_px``.
    default_object_area_m2 : float
        Apparent area of an object never detected yet, m² (0.005); once detected, each object's image
        area at 1 m (pixel count x depth², px m²) is learned from its detections' ``Observation.n_points``
        (a moving average of the logarithm), for the camera it is seen with.
    retro_min_support : int
        Re-resolution after the fact: when an object becomes missing, a cluster of at least this many
        recent mutually consistent false positives of its class, outside the gates of the other objects
        of the class, is re-explained as the object having moved there (2; 0 disables it).
    retro_memory_s, retro_memory_size : float, int
        How long (60 s) and how many (30 per class) false positives are remembered for that.
    window_frames : int
        Frames per ISAM2 window before it is marginalised and restarted (20).
    max_window_factors : int
        Factors per window that also close it (2000).
    relinearize_threshold : float
        ISAM2 relinearisation threshold (0.01).
    """

    initial_sigma_m: float = 0.05
    bearing_sigma_rad: float = 0.01
    range_sigma_m: float = 0.02
    range_sigma_per_m2: float = 0.005
    use_observation_covariance: bool = True
    pose_sigma_rad: float = 0.01
    pose_sigma_m: float = 0.02
    observation_bias_sigma_m: float = 0.05
    huber_k: float | None = None
    gate_probability: float = 0.9999
    coarse_gate_factor: float = 4.0
    detection_probability: float = 0.9
    detection_area50_px: float = 150.0
    detection_area_log_width: float = 0.5
    false_alarm_probability: float = 0.01
    false_positive_density_per_m3: float = 1e-3
    relocation_volume_m3: float = 200.0
    min_moved_probability: float = 1e-3
    other_class_radius_m: float = 0.5
    initial_existence: float = 0.99
    min_existence: float = 1e-4
    survival_rate_per_s: float = 1e-4
    missing_threshold: float = 0.2
    missing_sigma_m: float = 1.0
    relocation_sigma_m: float = 1.0
    min_range_m: float = 0.1
    image_margin_px: float = 4.0
    occlusion_margin_m: float = 0.15
    depth_patch_px: int = 2
    min_unoccluded_fraction: float = 0.8
    max_negative_sigma_m: float = 0.5
    min_expected_pixels: float = 30.0
    default_object_area_m2: float = 0.005
    retro_min_support: int = 2
    retro_memory_s: float = 60.0
    retro_memory_size: int = 30
    window_frames: int = 20
    max_window_factors: int = 2000
    relinearize_threshold: float = 0.01

    def __post_init__(self) -> None:
        positive = (
            "initial_sigma_m", "bearing_sigma_rad", "range_sigma_m", "pose_sigma_rad", "pose_sigma_m",
            "coarse_gate_factor", "false_positive_density_per_m3", "default_object_area_m2", "other_class_radius_m", "detection_area_log_width", "relocation_volume_m3", "missing_sigma_m",
            "relocation_sigma_m", "min_range_m", "max_negative_sigma_m", "relinearize_threshold",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValidationError(f"FactorGraphParams.{name} must be finite and > 0, got {v!r}")
        for name in ("detection_area50_px", "min_expected_pixels", "range_sigma_per_m2", "observation_bias_sigma_m", "survival_rate_per_s", "image_margin_px",
                     "occlusion_margin_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValidationError(f"FactorGraphParams.{name} must be finite and >= 0, got {v!r}")
        for name in ("gate_probability", "detection_probability", "false_alarm_probability", "initial_existence",
                     "min_existence", "missing_threshold", "min_unoccluded_fraction", "min_moved_probability"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v < 1.0):
                raise ValidationError(f"FactorGraphParams.{name} must be in (0, 1), got {v!r}")
        if self.huber_k is not None and not (math.isfinite(self.huber_k) and self.huber_k > 0):
            raise ValidationError(f"FactorGraphParams.huber_k must be None or > 0, got {self.huber_k!r}")
        if not (math.isfinite(self.retro_memory_s) and self.retro_memory_s >= 0):
            raise ValidationError(f"FactorGraphParams.retro_memory_s must be finite and >= 0, got {self.retro_memory_s!r}")
        for name in ("retro_min_support", "retro_memory_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValidationError(f"FactorGraphParams.{name} must be an integer >= 0, got {v!r}")
        for name in ("window_frames", "max_window_factors"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValidationError(f"FactorGraphParams.{name} must be a positive integer, got {v!r}")
        if isinstance(self.depth_patch_px, bool) or not isinstance(self.depth_patch_px, int) or self.depth_patch_px < 0:
            raise ValidationError(f"FactorGraphParams.depth_patch_px must be an integer >= 0, got {self.depth_patch_px!r}")

    @property
    def gate_d2(self) -> float:
        """The chi-square gate on the squared Mahalanobis distance (3 dof)."""
        return float(chi2_ppf(self.gate_probability, 3))


@dataclass
class _Detection:
    """A screened detection, ready for association and for a factor."""

    index: int
    cls: str
    z: np.ndarray  # world-frame mean (3,)
    R: np.ndarray  # world-frame covariance (3, 3)
    kind: str  # "camera" | "world"
    point_cam: np.ndarray | None = None
    range_m: float = 0.0
    br_sigmas: np.ndarray | None = None  # (3,) bearing, bearing, range
    T_world_cam: np.ndarray | None = None
    pose_cov: np.ndarray | None = None
    area_m2: float = 0.0  # pixel count x z², px m² (the image area at 1 m depth); 0 if unknown
    other_class: bool = False  # inside the gate of a tracked object of another class (a likely misclassification)


@dataclass
class _Window:
    """The current ISAM2 window."""

    isam: gtsam.ISAM2
    frames: int = 0
    factors: int = 0
    landmarks: dict[int, int] = field(default_factory=dict)  # object index -> landmark key


def _skew(p: np.ndarray) -> np.ndarray:
    x, y, z = p
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class FactorGraphEstimator:
    """GTSAM factor-graph estimator of object locations with covariances (see the module docstring).

    Parameters
    ----------
    params : FactorGraphParams, optional

    Attributes
    ----------
    params : FactorGraphParams
    stats : EstimatorStats
        ``frames``, ``matches``, ``relocations``, ``false_positives``, ``missed_detections``
        (negative information applied), ``became_missing``, ``marginal_queries``, ``windows_closed``,
        ``solver_failures`` and the ``skipped_*`` counters of bad input (``skipped_nan``,
        ``skipped_unknown_class``, ``skipped_bad_cov``, ``skipped_bad_range``, ``skipped_bad_pose``,
        ``skipped_bad_pose_cov``, ``skipped_bad_n_points``, ``skipped_bad_time``, ``skipped_bad_sensor``, ...).

    Examples
    --------
    >>> import numpy as np
    >>> from tmm_prob.belief import BeliefState, ObjectBelief
    >>> from tmm_prob.observation import Observation
    >>> est = FactorGraphEstimator()
    >>> est.initialize(BeliefState([ObjectBelief("mug_0", "mug", np.zeros(3))]))
    >>> r = est.update([Observation("mug", np.array([0.01, 0.0, 0.0]), np.eye(3) * 1e-4)], t=1.0)
    >>> r.assignments
    [('mug_0', 'match')]
    """

    def __init__(self, params: FactorGraphParams | None = None) -> None:
        if params is None:
            params = FactorGraphParams()
        if not isinstance(params, FactorGraphParams):
            raise InputTypeError(f"params must be a FactorGraphParams, got {type(params).__name__}")
        self.params = params
        self.stats = EstimatorStats()
        self._initialized = False

    # ------------------------------------------------------------------ set-up
    def initialize(self, objects: BeliefState) -> None:
        """Set β_initial: one landmark segment per object with a prior from its mean and covariance.

        Objects without a covariance get ``initial_sigma_m`` (isotropic).  Status, ``last_seen`` and
        ``n_obs`` are taken over.  Any previous state is discarded.
        """
        if not isinstance(objects, BeliefState):
            raise InputTypeError(f"objects must be a BeliefState, got {type(objects).__name__}")
        self._belief_cache: BeliefState | None = None
        p = self.params
        n = len(objects)
        self._ids = objects.ids
        self._index = {oid: k for k, oid in enumerate(self._ids)}
        self._cls = objects.class_labels()
        self._classes = frozenset(self._cls)
        groups: dict[str, list[int]] = {}
        for k, c in enumerate(self._cls):
            groups.setdefault(c, []).append(k)
        self._class_members = {c: np.array(v, dtype=int) for c, v in groups.items()}
        self._cls_code = {c: k for k, c in enumerate(groups)}
        self._cls_codes = np.array([self._cls_code[c] for c in self._cls], dtype=int)
        B = self._bias_cov()
        self._m0 = objects.positions().copy()
        self._S0 = np.empty((n, 3, 3))
        for k, o in enumerate(objects.objects()):
            self._S0[k] = o.cov if o.cov is not None else np.eye(3) * p.initial_sigma_m**2
        self._mu_q = self._m0.copy()
        self._P_q = self._S0 + B[None]
        self._version = np.zeros(n, dtype=np.int64)  # window version the cache was computed at
        self._p_exist = np.full(n, p.initial_existence)
        self._missing = np.array([o.status == "missing" for o in objects.objects()], dtype=bool)
        self._last_seen = np.array([np.nan if o.last_seen is None else o.last_seen for o in objects.objects()])
        self._n_obs = np.array([o.n_obs for o in objects.objects()], dtype=np.int64)
        self._n_segments = np.ones(n, dtype=np.int64)
        self._log_area = np.zeros(n)  # log of (pixel count x z²) of the object's detections, px m²
        self._area_known = np.zeros(n, dtype=bool)
        self._unexplained: dict[str, list[tuple[float, np.ndarray, np.ndarray]]] = {}  # recent false positives
        self._keys = KeyAllocator()
        self._graph_version = 1
        self._window = self._new_window()
        self._t: float | None = objects.t
        self._gate = p.gate_d2
        self._default_pose_cov = np.diag([p.pose_sigma_rad**2] * 3 + [p.pose_sigma_m**2] * 3)
        self._frame_memo = {}
        self._log_pd = math.log(p.detection_probability)
        self.stats = EstimatorStats()
        self._initialized = True

    def _new_window(self) -> _Window:
        ip = gtsam.ISAM2Params()
        ip.setRelinearizeThreshold(self.params.relinearize_threshold)
        return _Window(gtsam.ISAM2(ip))

    def _require(self) -> None:
        if not self._initialized:
            raise NotInitializedError("FactorGraphEstimator: call initialize(objects) before using it")

    def _bias_cov(self) -> np.ndarray:
        return np.eye(3) * self.params.observation_bias_sigma_m**2

    # ------------------------------------------------------------------ marginals
    def _stale(self, k: int) -> bool:
        return k in self._window.landmarks and self._version[k] != self._graph_version

    def _refresh(self, indices) -> None:
        """Re-query the marginals of the given objects where they are stale.

        A handful is queried one by one (``marginalCovariance``); a larger batch in one
        ``jointMarginalCovariance`` call, which costs about as much as a few single queries.
        """
        w = self._window
        todo = [int(k) for k in dict.fromkeys(int(k) for k in indices) if self._stale(int(k))]
        if not todo:
            return
        keys = [w.landmarks[k] for k in todo]
        if len(todo) >= _JOINT_QUERY_MIN:
            joint = w.isam.jointMarginalCovariance(gtsam.KeyVector(keys))
            covs = [joint.at(key, key) for key in keys]
            self.stats["joint_marginal_queries"] += 1
        else:
            covs = [w.isam.marginalCovariance(key) for key in keys]
        for k, key, P in zip(todo, keys, covs):
            P = np.asarray(P, dtype=float)
            self._mu_q[k] = w.isam.calculateEstimatePoint3(key)
            self._P_q[k] = 0.5 * (P + P.T)
            self._version[k] = self._graph_version
        self.stats["marginal_queries"] += len(todo)

    def _object_gaussian(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Reported (mean, cov) of object ``k``: the position ``p`` given the landmark ``q`` (bias model)."""
        mean, cov = self._object_gaussians(np.array([k]))
        return mean[0], cov[0]

    def _object_gaussians(self, index: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Reported means (M, 3) and covariances (M, 3, 3) of the objects ``index`` (default: all), in one batch.

        The position ``p`` given the landmark ``q`` (bias model): with the prior ``N(m0, S0)`` and the
        bias covariance ``B``, ``K = S0 (S0 + B)^-1``, ``mean = m0 + K (mu_q - m0)`` and
        ``cov = S0 - K S0 + K P_q K^T``; a missing object's covariance is inflated by ``missing_sigma_m``.
        """
        sel = slice(None) if index is None else index
        mu_q, P_q = self._mu_q[sel], self._P_q[sel]
        if self.params.observation_bias_sigma_m > 0:
            S0, m0 = self._S0[sel], self._m0[sel]
            S0_T = np.swapaxes(S0, 1, 2)
            K = np.swapaxes(np.linalg.solve(np.swapaxes(S0 + self._bias_cov()[None], 1, 2), S0_T), 1, 2)
            mean = m0 + (K @ (mu_q - m0)[:, :, None])[:, :, 0]
            cov = S0 - K @ S0 + K @ P_q @ np.swapaxes(K, 1, 2)
        else:
            mean, cov = mu_q.copy(), P_q.copy()
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
        missing = self._missing[sel]
        if missing.any():
            cov[missing] += np.eye(3) * self.params.missing_sigma_m**2
        return mean, cov

    # ------------------------------------------------------------------ queries
    def belief(self) -> BeliefState:
        """All objects: means, covariances (3x3, m²), status, last_seen and n_obs (a copy).

        Only landmarks of the current window whose marginal is stale are queried, and the
        result is cached until the next ``update``: repeated calls between frames cost a copy.
        """
        return self._shared_belief().copy()

    def _shared_belief(self) -> BeliefState:
        """:meth:`belief` without the copy: the cached belief itself, for the package's own readers
        (:func:`~tmm_prob.estimators.base.read_belief`; read it before the next update, never change it)."""
        self._require()
        if self._belief_cache is not None:  # nothing changed since the last call
            return self._belief_cache
        self._refresh(list(self._window.landmarks))
        means, covs = self._object_gaussians()
        # the estimator's own Gaussians are valid by construction (finite, symmetrised marginals): built unchecked
        objs = [ObjectBelief._unchecked(oid, self._cls[k], means[k], covs[k],
                                        "missing" if self._missing[k] else "tracked",
                                        None if np.isnan(last) else float(last), int(n))
                for k, (oid, last, n) in enumerate(zip(self._ids, self._last_seen, self._n_obs))]
        self._belief_cache = BeliefState(objs, t=self._t)
        return self._belief_cache

    def covariance(self, object_id: str) -> np.ndarray:
        """The 3x3 location covariance (m², world frame) of one object (inflated when missing).

        Raises
        ------
        KeyError
            For an unknown id.
        """
        self._require()
        k = self._lookup(object_id)
        self._refresh([k])
        return self._object_gaussian(k)[1]

    def mean(self, object_id: str) -> np.ndarray:
        """The location estimate (3,), metres, world frame, of one object."""
        self._require()
        k = self._lookup(object_id)
        self._refresh([k])
        return self._object_gaussian(k)[0]

    def existence(self, object_id: str) -> float:
        """Persistence probability of the object at its current segment (the persistence filter)."""
        self._require()
        return float(self._p_exist[self._lookup(object_id)])

    def segments(self, object_id: str) -> int:
        """Number of segments of the object so far (1 + the relocations judged)."""
        self._require()
        return int(self._n_segments[self._lookup(object_id)])

    def graph_size(self) -> tuple[int, int]:
        """(factors, landmarks) in the current ISAM2 window (bounded by the window parameters)."""
        self._require()
        return self._window.factors, len(self._window.landmarks)

    def _lookup(self, object_id: str) -> int:
        try:
            return self._index[object_id]
        except (KeyError, TypeError):
            raise KeyError(f"no object with id {object_id!r} in the estimator") from None

    # ------------------------------------------------------------------ update
    def update(
        self, observations: Sequence[Observation], t: float, sensor: SensorView | None = None
    ) -> UpdateResult:
        """Fuse one frame: associate, add factors, update ISAM2, apply negative information.

        Parameters
        ----------
        observations : sequence of Observation
            Camera observations (bearing-range factors) and/or world observations (unary factors).
        t : float
            Time of the frame, seconds.
        sensor : SensorView, optional
            What the camera could see (negative information); None disables negative information, and so
            does a view that is not usable (:func:`~tmm_prob.estimators.base.is_usable_sensor_view`), which
            is counted as ``skipped_bad_sensor``.

        Returns
        -------
        UpdateResult
            One assignment per input observation, the objects relocated and those that became missing.
            Bad detections are reported as ``skipped`` and counted in :attr:`stats`; a bad ``t`` skips the frame.
        """
        self._require()
        self._belief_cache = None  # every update may change the belief
        if isinstance(observations, Observation) or not isinstance(observations, Sequence):
            raise InputTypeError(f"observations must be a sequence of Observation, got {type(observations).__name__}")
        result = UpdateResult(t=float("nan"), assignments=[(None, "skipped")] * len(observations))
        try:
            t = float(t)
        except (TypeError, ValueError):
            t = float("nan")
        if not math.isfinite(t):
            self.stats["skipped_bad_time"] += 1
            return result
        result.t = t
        self.stats["frames"] += 1
        if sensor is not None and not is_usable_sensor_view(sensor):
            self.stats["skipped_bad_sensor"] += 1
            sensor = None
        p = self.params
        if self._t is not None:
            self._p_exist = np.maximum(
                survival_predict(self._p_exist, t - self._t, p.survival_rate_per_s), p.min_existence
            )
        self._t = t if self._t is None else max(self._t, t)

        self._frame_memo: dict = {}
        keep = screen_observations(observations, self._classes, self.stats, need_cov=True)
        by_class: dict[str, list[_Detection]] = {}
        for i in keep:
            det = self._prepare(i, observations[i])
            if det is not None:
                by_class.setdefault(det.cls, []).append(det)

        self._refresh_candidates(by_class)
        self._flag_other_class(by_class)
        decisions: list[tuple[_Detection, str, int | None]] = []
        for cls, dets in by_class.items():
            decisions.extend(self._associate(cls, dets))

        assigned = self._apply(decisions, t, result)
        if sensor is not None:
            self._negative_information(sensor, assigned)
        below = (self._p_exist < p.missing_threshold) & ~self._missing
        if assigned:
            below[list(assigned)] = False  # an object seen in this frame is tracked, whatever its persistence
        for k in np.flatnonzero(below):
            self._missing[k] = True
            result.missing.append(self._ids[k])
            self.stats["became_missing"] += 1
            if p.retro_min_support > 0:
                self._retro_relocate(int(k), result)
        self._forget_unexplained(t)
        w = self._window
        if w.frames >= p.window_frames or w.factors >= p.max_window_factors:
            self._close_window()
        return result

    def _memo_key(self, tag: str, value) -> tuple | None:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            return None
        return (tag, arr.shape, arr.tobytes())

    def _checked_pose(self, T_in) -> np.ndarray | None:
        """``T_world_cam`` as a float array if rigid, else None (memoised per frame: one pose, many detections)."""
        key = self._memo_key("T", T_in)
        if key is None:
            return None
        if key not in self._frame_memo:
            T = np.asarray(T_in, dtype=float)
            self._frame_memo[key] = T if is_rigid_transform(T) else None
        return self._frame_memo[key]

    def _checked_pose_cov(self, C_in) -> np.ndarray | None:
        """The pose covariance (6, 6) if valid (the default one for None), else None (memoised per frame)."""
        if C_in is None:
            return self._default_pose_cov
        key = self._memo_key("C", C_in)
        if key is None:
            return None
        if key not in self._frame_memo:
            C = np.asarray(C_in, dtype=float)
            self._frame_memo[key] = 0.5 * (C + C.T) if is_usable_covariance(C, size=6) else None
        return self._frame_memo[key]

    def _prepare(self, i: int, obs: Observation) -> _Detection | None:
        """World-frame Gaussian of one screened detection, and its factor data; None (counted) if unusable."""
        p = self.params
        R_obs = 0.5 * (np.asarray(obs.cov, dtype=float) + np.asarray(obs.cov, dtype=float).T)
        if obs.kind == "world":
            return _Detection(i, obs.cls, np.asarray(obs.mean, dtype=float), R_obs, "world")
        if not is_finite_point(obs.point_cam):
            self.stats["skipped_nan"] += 1
            return None
        pc = np.asarray(obs.point_cam, dtype=float)
        r = float(np.linalg.norm(pc))
        if pc[2] <= 0.0 or r < p.min_range_m:
            self.stats["skipped_bad_range"] += 1
            return None
        T = self._checked_pose(obs.T_world_cam)
        if T is None:
            self.stats["skipped_bad_pose"] += 1
            return None
        pose_cov = self._checked_pose_cov(obs.pose_cov)
        if pose_cov is None:
            self.stats["skipped_bad_pose_cov"] += 1
            return None
        # image area at 1 m depth; an infinite one would turn the object's learned area into NaN
        area_m2 = float(obs.n_points) * float(pc[2]) * float(pc[2]) if is_valid_point_count(obs.n_points) else math.nan
        if not math.isfinite(area_m2):
            self.stats["skipped_bad_n_points"] += 1
            return None
        u = pc / r
        var_b = p.bearing_sigma_rad**2
        var_r = (p.range_sigma_m + p.range_sigma_per_m2 * r * r) ** 2
        if p.use_observation_covariance and obs.cov_cam is not None:
            if not is_usable_covariance(obs.cov_cam):
                self.stats["skipped_bad_cov"] += 1
                return None
            C = np.asarray(obs.cov_cam, dtype=float)
            P_perp = _EYE3 - np.outer(u, u)
            M = P_perp @ C @ P_perp  # lateral part: eigenvalues (l1, l2, 0)
            tr = M[0, 0] + M[1, 1] + M[2, 2]
            prod = 0.5 * (tr * tr - float(np.sum(M * M)))
            lat_max = 0.5 * tr + math.sqrt(max(0.25 * tr * tr - prod, 0.0))
            var_r = max(var_r, float(u @ C @ u))
            var_b = max(var_b, lat_max / (r * r))
        Rot = T[:3, :3]
        uu = np.outer(u, u)
        C_cam = (var_r - var_b * r * r) * uu + (var_b * r * r) * _EYE3
        J = np.empty((3, 6))
        J[:, :3] = -Rot @ _skew(pc)
        J[:, 3:] = Rot
        R = Rot @ C_cam @ Rot.T + J @ pose_cov @ J.T
        z = Rot @ pc + T[:3, 3]
        sig = np.sqrt(np.array([var_b, var_b, var_r]))
        return _Detection(i, obs.cls, z, 0.5 * (R + R.T), "camera", pc, r, sig, T, pose_cov, area_m2)

    # ------------------------------------------------------------------ association
    def _match_terms(self, members: np.ndarray, Z: np.ndarray, Rs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Squared Mahalanobis distances and log-determinants (n, m) of the detections vs. the members."""
        S = self._P_q[members][None, :, :, :] + Rs[:, None, :, :]  # (n, m, 3, 3)
        d = Z[:, None, :] - self._mu_q[members][None, :, :]  # (n, m, 3)
        L = np.linalg.cholesky(S)
        y = np.linalg.solve(L, d[..., None])[..., 0]
        d2 = np.einsum("nmi,nmi->nm", y, y)
        logdet = 2.0 * np.log(np.diagonal(L, axis1=2, axis2=3)).sum(axis=2)
        return d2, logdet

    def _refresh_candidates(self, by_class: dict[str, list[_Detection]]) -> None:
        """Re-query, in one batch, the stale marginals of the objects a detection could match.

        A candidate is an object of a detected class whose stale marginal already puts some
        detection within ``coarse_gate_factor`` times the gate; the others cannot match.
        """
        todo: list[np.ndarray] = []
        for cls, dets in by_class.items():
            members = self._class_members[cls]
            stale = np.array([self._stale(int(k)) for k in members], dtype=bool)
            if not stale.any():
                continue
            d2, _ = self._match_terms(members[stale], np.array([d.z for d in dets]), np.array([d.R for d in dets]))
            near = d2.min(axis=0) <= self.params.coarse_gate_factor * self._gate
            todo.append(members[stale][near])
        if todo:
            self._refresh(np.concatenate(todo))

    def _flag_other_class(self, by_class: dict[str, list[_Detection]]) -> None:
        """Flag detections that sit on a tracked object of another class: a misclassification is likelier there
        than a relocation, so such a detection may match but never relocate (cached marginals, no queries)."""
        dets = [d for ds in by_class.values() for d in ds]
        if not dets:
            return
        Z = np.array([d.z for d in dets])
        near = np.linalg.norm(Z[:, None, :] - self._mu_q[None, :, :], axis=2) <= self.params.other_class_radius_m
        cls_idx = np.array([self._cls_code[d.cls] for d in dets])
        near &= (self._cls_codes[None, :] != cls_idx[:, None]) & ~self._missing[None, :]
        for i, j in zip(*np.nonzero(near)):
            d = dets[i]
            if d.other_class:
                continue
            S = self._P_q[j] + d.R
            r = d.z - self._mu_q[j]
            if float(r @ np.linalg.solve(S, r)) <= self._gate:
                d.other_class = True

    def _associate(self, cls: str, dets: list[_Detection]) -> list[tuple[_Detection, str, int | None]]:
        p = self.params
        members = self._class_members[cls]
        Z = np.array([d.z for d in dets])
        Rs = np.array([d.R for d in dets])
        d2, logdet = self._match_terms(members, Z, Rs)
        pe = self._p_exist[members]
        log_miss = np.log(pe * (1.0 - p.detection_probability) + (1.0 - pe))
        match = 0.5 * (d2 + logdet + 3.0 * _LOG_2PI) - np.log(pe)[None] - self._log_pd + log_miss[None]
        match[d2 > self._gate] = np.inf
        moved = np.maximum(1.0 - pe, p.min_moved_probability)
        reloc = np.broadcast_to(-np.log(moved) - self._log_pd + math.log(p.relocation_volume_m3) + log_miss, d2.shape)
        reloc = np.where(d2 > self._gate, reloc, np.inf)  # a relocation is to somewhere outside the object's gate
        other = np.array([d.other_class for d in dets])
        if other.any():
            reloc = np.where(other[:, None], np.inf, reloc)
        fp = -math.log(p.false_positive_density_per_m3)
        out = []
        for a in gated_assignment(match, reloc, fp):
            det = dets[a.detection]
            if a.kind == "false_positive":
                out.append((det, "false_positive", None))
            else:
                out.append((det, a.kind, int(members[a.target])))
        return out

    # ------------------------------------------------------------------ factors
    def _landmark_noise(self, cov: np.ndarray) -> gtsam.noiseModel.Base:
        return gtsam.noiseModel.Gaussian.Covariance(np.ascontiguousarray(cov))

    def _br_noise(self, sigmas: np.ndarray) -> gtsam.noiseModel.Base:
        base = gtsam.noiseModel.Diagonal.Sigmas(sigmas)
        if self.params.huber_k is None:
            return base
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(self.params.huber_k), base)

    def _apply(self, decisions, t: float, result: UpdateResult) -> set[int]:
        """Turn the decisions into factors, update ISAM2 and the bookkeeping; returns the objects explained."""
        p = self.params
        w = self._window
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        new_landmarks: dict[int, int] = {}
        pose_keys: list[tuple[np.ndarray, int]] = []
        assigned: set[int] = set()
        B = self._bias_cov()

        def landmark(k: int) -> int:
            if k in new_landmarks:
                return new_landmarks[k]
            if k in w.landmarks:
                return w.landmarks[k]
            key = self._keys.landmark()
            graph.add(gtsam.PriorFactorPoint3(key, self._mu_q[k].copy(), self._landmark_noise(self._P_q[k])))
            values.insert(key, self._mu_q[k].copy())
            new_landmarks[k] = key
            return key

        def pose(det: _Detection) -> int:
            for T, key in pose_keys:
                if np.array_equal(T, det.T_world_cam):
                    return key
            key = self._keys.pose()
            P3 = gtsam.Pose3(det.T_world_cam)
            graph.add(gtsam.PriorFactorPose3(key, P3, gtsam.noiseModel.Gaussian.Covariance(det.pose_cov)))
            values.insert(key, P3)
            pose_keys.append((det.T_world_cam, key))
            return key

        for det, kind, k in decisions:
            if kind == "false_positive":
                result.assignments[det.index] = (None, "false_positive")
                self.stats["false_positives"] += 1
                if p.retro_min_support > 0 and not det.other_class:
                    self._unexplained.setdefault(det.cls, []).append((t, det.z, det.R))
                continue
            if k in assigned:  # cannot happen with a 1:1 assignment within a class; guard anyway
                result.assignments[det.index] = (None, "false_positive")
                self.stats["false_positives"] += 1
                continue
            if kind == "relocation":
                # a new segment: fresh key with a broad prior at the detection; the old one is frozen
                self._m0[k] = det.z
                self._S0[k] = np.eye(3) * p.relocation_sigma_m**2
                self._mu_q[k] = det.z
                self._P_q[k] = self._S0[k] + B
                w.landmarks.pop(k, None)
                new_landmarks.pop(k, None)
                self._version[k] = self._graph_version
                self._p_exist[k] = p.initial_existence
                self._n_segments[k] += 1
                result.relocated.append(self._ids[k])
                self.stats["relocations"] += 1
            else:
                self.stats["matches"] += 1
            key = landmark(k)
            if det.kind == "camera":
                graph.add(
                    gtsam.BearingRangeFactor3D(
                        pose(det), key, gtsam.Unit3(det.point_cam), det.range_m, self._br_noise(det.br_sigmas)
                    )
                )
            else:
                graph.add(gtsam.PriorFactorPoint3(key, det.z.copy(), self._landmark_noise(det.R)))
            self._p_exist[k] = detection_update(self._p_exist[k], 1.0 - p.detection_probability,
                                                p.false_alarm_probability)
            self._missing[k] = False
            self._last_seen[k] = t
            self._n_obs[k] += 1
            if det.kind == "camera" and det.area_m2 > 0:
                a = math.log(det.area_m2)
                self._log_area[k] = a if not self._area_known[k] else self._log_area[k] + 0.2 * (a - self._log_area[k])
                self._area_known[k] = True
            assigned.add(k)
            result.assignments[det.index] = (self._ids[k], kind)

        if graph.size() == 0:
            return assigned
        try:
            w.isam.update(graph, values)
        except RuntimeError as exc:  # e.g. an indeterminant system: drop this frame's factors, keep the map
            logger.warning("ISAM2 update failed (%s); the window is rebuilt without this frame's factors", exc)
            self.stats["solver_failures"] += 1
            self._rebuild_window()
            return assigned
        w.landmarks.update(new_landmarks)
        w.factors += graph.size()
        if pose_keys:
            w.frames += 1
        self._graph_version += 1
        return assigned

    def _rebuild_window(self) -> None:
        """Start a fresh window from the cached marginals (after a solver failure)."""
        for k in list(self._window.landmarks):
            try:
                self._refresh([k])
            except RuntimeError:
                pass
        self._window = self._new_window()
        self._graph_version += 1

    def _close_window(self) -> None:
        """Marginalise every landmark of the window (store its marginal) and start a fresh ISAM2."""
        self._refresh(list(self._window.landmarks))
        self._window = self._new_window()
        self._graph_version += 1
        self.stats["windows_closed"] += 1

    # ------------------------------------------------------------------ re-resolution after the fact
    def _forget_unexplained(self, t: float) -> None:
        p = self.params
        for cls, items in self._unexplained.items():
            if items and (t - items[0][0] > p.retro_memory_s or len(items) > p.retro_memory_size):
                self._unexplained[cls] = [it for it in items if t - it[0] <= p.retro_memory_s][-p.retro_memory_size:]

    def _retro_relocate(self, k: int, result: UpdateResult) -> None:
        """Re-explain recent false positives of object ``k``'s class as ``k`` having moved there.

        When ``k`` has just become missing, the unexplained detections of its class that are
        outside the gate of every other object of the class (the map may have changed since they
        were made) and of ``k``'s old segment are clustered (pairwise ``d² <= gate`` with the two
        detections' covariances); the largest cluster with ``retro_min_support`` members becomes
        ``k``'s new segment: a broad prior at the cluster's mean and one unary world factor per
        member (their pose uncertainty is inside their covariances).
        """
        p = self.params
        cls = self._cls[k]
        items = self._unexplained.get(cls, [])
        if len(items) < p.retro_min_support:
            return
        Z = np.array([it[1] for it in items])
        Rs = np.array([it[2] for it in items])
        members = self._class_members[cls]
        others = members[~self._missing[members]]
        self._refresh(others)
        ok = np.ones(len(items), dtype=bool)
        for group in (others, np.array([k])):
            if group.size:
                d2, _ = self._match_terms(group, Z, Rs)
                ok &= (d2 > self._gate).all(axis=1)
        cand = np.flatnonzero(ok)
        if cand.size < p.retro_min_support:
            return
        d = Z[cand][:, None, :] - Z[cand][None, :, :]
        S = Rs[cand][:, None] + Rs[cand][None, :]
        pair = np.einsum("abi,abi->ab", d, np.linalg.solve(S, d[..., None])[..., 0]) <= self._gate
        best = int(np.argmax(pair.sum(axis=1)))
        cluster = cand[pair[best]]
        if cluster.size < p.retro_min_support:
            return
        info = np.linalg.inv(Rs[cluster]).sum(axis=0)
        centre = np.linalg.solve(info, np.einsum("nij,nj->i", np.linalg.inv(Rs[cluster]), Z[cluster]))
        B = self._bias_cov()
        self._m0[k] = centre
        self._S0[k] = np.eye(3) * p.relocation_sigma_m**2
        self._mu_q[k] = centre
        self._P_q[k] = self._S0[k] + B
        w = self._window
        w.landmarks.pop(k, None)
        key = self._keys.landmark()
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        graph.add(gtsam.PriorFactorPoint3(key, centre.copy(), self._landmark_noise(self._P_q[k])))
        values.insert(key, centre.copy())
        for j in cluster:
            graph.add(gtsam.PriorFactorPoint3(key, Z[j].copy(), self._landmark_noise(Rs[j])))
        try:
            w.isam.update(graph, values)
        except RuntimeError as exc:
            logger.warning("ISAM2 update failed in a re-resolution (%s); the window is rebuilt", exc)
            self.stats["solver_failures"] += 1
            self._rebuild_window()
            return
        w.landmarks[k] = key
        w.factors += graph.size()
        self._graph_version += 1
        self._version[k] = 0
        self._p_exist[k] = p.initial_existence
        for _ in cluster:
            self._p_exist[k] = detection_update(self._p_exist[k], 1.0 - p.detection_probability,
                                                p.false_alarm_probability)
        self._missing[k] = False
        self._n_segments[k] += 1
        self._n_obs[k] += int(cluster.size)
        self._last_seen[k] = max(items[j][0] for j in cluster)
        keep = set(range(len(items))) - set(cluster.tolist())
        self._unexplained[cls] = [items[j] for j in sorted(keep)]
        result.relocated.append(self._ids[k])
        self.stats["retro_relocations"] += 1

    # ------------------------------------------------------------------ negative information
    def _negative_information(self, sensor: SensorView, assigned: set[int]) -> None:
        """Missed-detection updates of the objects that should have been seen but were not."""
        p = self.params
        n = len(self._ids)
        cand = np.ones(n, dtype=bool)
        if assigned:
            cand[list(assigned)] = False
        idx = np.flatnonzero(cand)
        if idx.size == 0:
            return
        T = np.asarray(sensor.T_world_cam, dtype=float)
        Rot, tr = T[:3, :3], T[:3, 3]
        pc = (self._mu_q[idx] - tr) @ Rot  # camera frame: R^T (x - t)
        rng_m = np.linalg.norm(pc, axis=1)
        ok = (pc[:, 2] > p.min_range_m) & (rng_m <= float(sensor.max_range_m))
        if not ok.any():
            return
        idx, pc = idx[ok], pc[ok]
        cam = sensor.camera
        uv, zc = cam.project(pc)
        inside = cam.in_image(uv, margin_px=p.image_margin_px)
        if not inside.any():
            return
        idx, pc, uv, zc = idx[inside], pc[inside], uv[inside], zc[inside]
        # uncertainty of each object along the viewing ray (camera z)
        Pc = np.einsum("ji,njk,kl->nil", Rot, self._P_q[idx], Rot)
        sig_max = np.sqrt(np.linalg.eigvalsh(Pc)[:, -1])
        px_m2 = np.where(self._area_known[idx], np.exp(self._log_area[idx]), p.default_object_area_m2 * cam.fx * cam.fy)
        expected_px = px_m2 / (zc * zc)
        sharp = (sig_max <= p.max_negative_sigma_m) & (expected_px >= p.min_expected_pixels)
        idx, uv, zc, Pc = idx[sharp], uv[sharp], zc[sharp], Pc[sharp]
        if idx.size == 0:
            return
        if sensor.depth is None:
            visible = np.ones(idx.size, dtype=bool)
        else:
            depth = np.asarray(sensor.depth, dtype=float)
            h = p.depth_patch_px
            cols = np.floor(uv[:, 0]).astype(int)
            rows = np.floor(uv[:, 1]).astype(int)
            off = np.arange(-h, h + 1)
            rr = np.clip(rows[:, None, None] + off[None, :, None], 0, cam.height - 1)
            cc = np.clip(cols[:, None, None] + off[None, None, :], 0, cam.width - 1)
            patch = depth[rr, cc].reshape(idx.size, -1)
            valid = np.isfinite(patch) & (patch > 0)
            tol = p.occlusion_margin_m + 2.0 * np.sqrt(np.maximum(Pc[:, 2, 2], 0.0))
            free = valid & (patch >= (zc - tol)[:, None])
            visible = free.mean(axis=1) >= p.min_unoccluded_fraction
        idx, px = idx[visible], expected_px[sharp][visible]
        if idx.size == 0:
            return
        pd = np.full(idx.size, p.detection_probability)
        if p.detection_area50_px > 0:
            pd = pd / (1.0 + np.exp(-(np.log(px) - math.log(p.detection_area50_px)) / p.detection_area_log_width))
        self._p_exist[idx] = np.maximum(
            miss_update(self._p_exist[idx], 1.0 - pd, p.false_alarm_probability), p.min_existence
        )
        self.stats["missed_detections"] += int(idx.size)
