"""A person track from sparse sightings: a constant-velocity Kalman filter in the floor plane.

The state is ``[x, y, vx, vy]`` (metres, metres per second, world frame);
the process model is the continuous white-noise-acceleration model
discretised over the actual time between sightings (Bar-Shalom, Li and
Kirubarajan, *Estimation with Applications to Tracking and Navigation*,
section 6.2.2), so a long gap grows the uncertainty as ``q dt³ / 3``.  The
filter is :class:`filterpy.kalman.KalmanFilter`; the smoothed states come from
its Rauch–Tung–Striebel smoother with the per-step transition and noise
matrices.

A streaming track never raises on one bad sighting: it repairs what can be
repaired (a NaN gaze, an invalid covariance, a position inside a wall) and
skips what cannot (a non-finite time or position, a sighting older than the
last one, a sighting far off the map, an implausible jump), counting each
case in :attr:`PersonTrack.stats` and logging a warning.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from .._chi2 import chi2_ppf

from ..errors import InputTypeError, ValidationError
from ..estimators.base import EstimatorStats
from ..observation import PersonSighting
from ..validation import check_int, check_positive, check_probability, is_finite_vector, is_valid_covariance
from ..world.occupancy import OccupancyGrid
from .trajectory import FreeSpace

__all__ = ["TrackParams", "TrackState", "PersonTrack", "clean_sighting"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrackParams:
    """Parameters of :class:`PersonTrack`.

    Attributes
    ----------
    accel_noise_m2_s3 : float
        Power spectral density ``q`` of the white acceleration noise, m²/s³
        (about 0.5 for a person walking and turning).
    initial_speed_sigma_m_s : float
        1-sigma of each velocity component when a track starts, m/s.
    min_position_sigma_m : float
        Floor on the measurement standard deviation of a sighting, metres
        (a perception covariance that claims millimetres is not trusted).
    default_position_sigma_m : float
        Standard deviation used when a sighting's covariance is invalid, metres.
    gate_prob : float
        Probability of the chi-square (2 degrees of freedom) gate on the
        innovation: a sighting farther than ``chi2.ppf(gate_prob, 2)`` in
        squared Mahalanobis distance is rejected as an implausible jump.
    max_speed_m_s : float
        A jump that implies a speed above this (after allowing 3 sigma of
        position uncertainty) is rejected too, m/s.
    max_consecutive_gated : int
        After this many rejected sightings in a row the track restarts at the
        latest one (the track was wrong, not every sighting).
    max_snap_m : float
        With a grid: a sighting inside a blocked cell or off the map is moved
        to the nearest free cell if that is at most this far, metres;
        otherwise it is skipped.
    nan_gaze_sigma_rad : float
        Gaze uncertainty given to a sighting whose gaze was NaN and was
        replaced by the direction of motion, radians.
    min_speed_for_heading_m_s : float
        Below this speed the direction of motion says nothing about the gaze,
        and a NaN gaze becomes the previous gaze (or, with none, an unknown
        gaze with sigma pi), m/s.
    max_history : int
        Filtered states kept for smoothing (bounds memory in long runs).
    """

    accel_noise_m2_s3: float = 0.5
    initial_speed_sigma_m_s: float = 1.0
    min_position_sigma_m: float = 0.03
    default_position_sigma_m: float = 0.3
    gate_prob: float = 0.9999
    max_speed_m_s: float = 3.0
    max_consecutive_gated: int = 3
    max_snap_m: float = 1.0
    nan_gaze_sigma_rad: float = 0.8
    min_speed_for_heading_m_s: float = 0.2
    max_history: int = 5000

    def __post_init__(self) -> None:
        for name in (
            "accel_noise_m2_s3", "initial_speed_sigma_m_s", "min_position_sigma_m", "default_position_sigma_m",
            "max_speed_m_s", "nan_gaze_sigma_rad",
        ):
            check_positive(getattr(self, name), name)
        check_positive(self.max_snap_m, "max_snap_m", allow_zero=True)
        check_positive(self.min_speed_for_heading_m_s, "min_speed_for_heading_m_s", allow_zero=True)
        p = check_probability(self.gate_prob, "gate_prob")
        if not 0.0 < p < 1.0:
            raise ValidationError(f"gate_prob must be in (0, 1), got {self.gate_prob!r}")
        for name in ("max_consecutive_gated", "max_history"):
            check_int(getattr(self, name), name, 1)


@dataclass(frozen=True)
class TrackState:
    """The track at one time.

    Attributes
    ----------
    t : float
        Seconds.
    position : ndarray, shape (2,)
        Floor-plane position, metres, world frame.
    velocity : ndarray, shape (2,)
        m/s, world frame.
    cov : ndarray, shape (4, 4)
        Covariance of ``[x, y, vx, vy]``.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    cov: np.ndarray

    @property
    def position_cov(self) -> np.ndarray:
        """Covariance of the position, shape (2, 2), m²."""
        return self.cov[:2, :2]


def _transition(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of the discretised white-noise-acceleration model over ``dt`` seconds."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    q11, q12, q22 = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt
    Q = np.array(
        [[q11, 0.0, q12, 0.0], [0.0, q11, 0.0, q12], [q12, 0.0, q22, 0.0], [0.0, q12, 0.0, q22]]
    )
    return F, Q


def _unit_heading(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw), math.sin(yaw), 0.0])


def clean_sighting(
    sighting: object,
    stats: EstimatorStats,
    params: TrackParams,
    free_space: FreeSpace | None = None,
    fallback_gaze: tuple[np.ndarray, float] | None = None,
) -> PersonSighting | None:
    """Screen one sighting: the repaired sighting, or None when it must be skipped.

    Repairs (counted in ``stats``): an invalid position covariance becomes
    isotropic with ``default_position_sigma_m`` (``repaired_cov``); a
    non-finite gaze, or one without a horizontal component, becomes
    ``fallback_gaze`` ``(gaze, sigma)`` or an unknown gaze with sigma pi
    (``repaired_gaze``); with ``free_space``, a position in a blocked cell or
    off the map moves to the nearest free cell (``snapped_position``).
    Skips: not a :class:`PersonSighting` (``skipped_not_sighting``),
    non-finite time or position (``skipped_nan``), a position farther than
    ``max_snap_m`` from free space (``skipped_off_map``).
    """
    if not isinstance(sighting, PersonSighting):
        stats["skipped_not_sighting"] += 1
        log.warning("skipped a sighting of type %s", type(sighting).__name__)
        return None
    try:
        t = float(sighting.t)
    except (TypeError, ValueError):
        t = math.nan
    if not math.isfinite(t) or not is_finite_vector(sighting.position):
        stats["skipped_nan"] += 1
        log.warning("skipped a sighting with a non-finite time or position (t=%r)", sighting.t)
        return None
    position = np.asarray(sighting.position, dtype=float).copy()
    changes: dict = {"t": t}
    if not is_valid_covariance(sighting.position_cov) or np.shape(sighting.position_cov) != (3, 3):
        stats["repaired_cov"] += 1
        log.warning("sighting at t=%.3f: invalid position_cov replaced by %.2f m isotropic", t,
                    params.default_position_sigma_m)
        changes["position_cov"] = np.eye(3) * params.default_position_sigma_m**2
    gaze = np.asarray(sighting.gaze, dtype=float) if sighting.gaze is not None else np.full(3, np.nan)
    sigma = sighting.gaze_sigma_rad
    sigma_ok = isinstance(sigma, (int, float, np.floating)) and math.isfinite(float(sigma)) and float(sigma) > 0
    if gaze.shape != (3,) or not np.all(np.isfinite(gaze)) or np.hypot(gaze[0], gaze[1]) < 1e-9 or not sigma_ok:
        # perception's documented "position only" sighting: gaze all NaN, sigma infinite — expected, not a fault
        position_only = gaze.shape == (3,) and bool(np.all(np.isnan(gaze))) and (
            isinstance(sigma, (int, float, np.floating)) and math.isinf(float(sigma)))
        stats["position_only_gaze" if position_only else "repaired_gaze"] += 1
        if fallback_gaze is not None:
            changes["gaze"], changes["gaze_sigma_rad"] = fallback_gaze[0].copy(), float(fallback_gaze[1])
        else:
            changes["gaze"], changes["gaze_sigma_rad"] = np.array([1.0, 0.0, 0.0]), math.pi
        (log.debug if position_only else log.warning)(
            "sighting at t=%.3f: %s gaze replaced (sigma %.2f rad)", t,
            "position-only" if position_only else "invalid", changes["gaze_sigma_rad"])
    else:
        changes["gaze"] = gaze / np.linalg.norm(gaze)
        changes["gaze_sigma_rad"] = float(sigma)
    if free_space is not None:
        snapped, moved = free_space.snap(position[:2])
        if moved:
            dist = float(np.linalg.norm(snapped - position[:2]))
            if dist > params.max_snap_m:
                stats["skipped_off_map"] += 1
                log.warning("skipped a sighting at t=%.3f: %.2f m from free space (> max_snap_m %.2f)", t, dist,
                            params.max_snap_m)
                return None
            stats["snapped_position"] += 1
            log.warning("sighting at t=%.3f in a blocked cell or off the map: snapped by %.2f m", t, dist)
            position[:2] = snapped
    changes["position"] = position
    return replace(sighting, **changes)


class PersonTrack:
    """Constant-velocity Kalman track of the person in the floor plane.

    Parameters
    ----------
    params : TrackParams, optional
    grid : OccupancyGrid, optional
        When given, sightings inside blocked cells or off the map are snapped
        to free space (or skipped when too far from it).

    Attributes
    ----------
    stats : EstimatorStats
        ``accepted``, ``initialised``, ``gated_mahalanobis``, ``gated_speed``,
        ``track_reset``, ``skipped_out_of_order``, and the repair / skip
        counters of :func:`clean_sighting`.

    Examples
    --------
    >>> import numpy as np
    >>> from tmm_prob.observation import PersonSighting
    >>> trk = PersonTrack()
    >>> for k in range(3):
    ...     _ = trk.update(PersonSighting(k, np.array([k * 1.0, 0, 0]), np.eye(3) * 0.01, np.array([1.0, 0, 0])))
    >>> bool(abs(trk.state().velocity[0] - 1.0) < 0.3)
    True
    """

    def __init__(self, params: TrackParams | None = None, grid: OccupancyGrid | None = None) -> None:
        if params is not None and not isinstance(params, TrackParams):
            raise InputTypeError(f"params must be TrackParams, got {type(params).__name__}")
        if grid is not None and not isinstance(grid, OccupancyGrid):
            raise InputTypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        self.params = params or TrackParams()
        self.free_space = None if grid is None else FreeSpace(grid)
        self.stats = EstimatorStats()
        self._kf = None
        self._t: float | None = None
        self._last: PersonSighting | None = None
        self._n_gated = 0
        self._gated_last: PersonSighting | None = None
        n = self.params.max_history
        self._hist_t: deque[float] = deque(maxlen=n)
        self._hist_x: deque[np.ndarray] = deque(maxlen=n)
        self._hist_P: deque[np.ndarray] = deque(maxlen=n)
        self._hist_F: deque[np.ndarray] = deque(maxlen=n)
        self._hist_Q: deque[np.ndarray] = deque(maxlen=n)

    # ------------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        """Whether the track holds a state."""
        return self._kf is not None

    @property
    def last_sighting(self) -> PersonSighting | None:
        """The last accepted sighting (after repairs and snapping), or None."""
        return self._last

    def _measurement_cov(self, s: PersonSighting) -> np.ndarray:
        R = np.asarray(s.position_cov, dtype=float)[:2, :2].copy()
        floor = self.params.min_position_sigma_m**2
        w, V = np.linalg.eigh(0.5 * (R + R.T))
        return (V * np.maximum(w, floor)) @ V.T

    def _start(self, s: PersonSighting) -> None:
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x = np.array([s.position[0], s.position[1], 0.0, 0.0])
        P = np.zeros((4, 4))
        P[:2, :2] = self._measurement_cov(s)
        P[2, 2] = P[3, 3] = self.params.initial_speed_sigma_m_s**2
        kf.P = P
        kf.H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
        self._kf = kf
        self._t = float(s.t)
        for h in (self._hist_t, self._hist_x, self._hist_P, self._hist_F, self._hist_Q):
            h.clear()
        self._record(np.eye(4), np.zeros((4, 4)))
        self._n_gated = 0

    def _record(self, F: np.ndarray, Q: np.ndarray) -> None:
        kf = self._kf
        self._hist_t.append(self._t)
        self._hist_x.append(kf.x.copy())
        self._hist_P.append(kf.P.copy())
        self._hist_F.append(F)
        self._hist_Q.append(Q)

    def _fallback_gaze(self) -> tuple[np.ndarray, float] | None:
        p = self.params
        if self._kf is not None:
            v = self._kf.x[2:]
            if float(np.hypot(*v)) >= p.min_speed_for_heading_m_s:
                return _unit_heading(math.atan2(v[1], v[0])), p.nan_gaze_sigma_rad
        if self._last is not None:
            return np.asarray(self._last.gaze, dtype=float), max(float(self._last.gaze_sigma_rad),
                                                                  p.nan_gaze_sigma_rad)
        return None

    def update(self, sighting: PersonSighting) -> str:
        """Fuse one sighting; never raises on bad data.

        Returns
        -------
        str
            ``"initialised"``, ``"accepted"``, ``"gated"``, ``"reset"`` or ``"skipped"``.
        """
        s = clean_sighting(sighting, self.stats, self.params, self.free_space, self._fallback_gaze())
        if s is None:
            return "skipped"
        if self._kf is None:
            self._start(s)
            self._last = s
            self.stats["initialised"] += 1
            return "initialised"
        dt = s.t - self._t
        if dt < 0.0:
            self.stats["skipped_out_of_order"] += 1
            log.warning("skipped a sighting at t=%.3f older than the track (t=%.3f)", s.t, self._t)
            return "skipped"
        kf = self._kf
        F, Q = _transition(dt, self.params.accel_noise_m2_s3)
        x_pred = F @ kf.x
        P_pred = F @ kf.P @ F.T + Q
        R = self._measurement_cov(s)
        z = np.asarray(s.position[:2], dtype=float)
        innov = z - x_pred[:2]
        S = P_pred[:2, :2] + R
        d2 = float(innov @ np.linalg.solve(S, innov))
        jump = float(np.linalg.norm(z - kf.x[:2]))
        slack = 3.0 * math.sqrt(max(np.linalg.eigvalsh(kf.P[:2, :2] + R).max(), 0.0))
        too_fast = dt > 0 and (jump - slack) / dt > self.params.max_speed_m_s
        if d2 > chi2_ppf(self.params.gate_prob, 2) or too_fast:
            self.stats["gated_speed" if too_fast else "gated_mahalanobis"] += 1
            self._n_gated += 1
            log.warning("sighting at t=%.3f gated (d2=%.1f, jump %.2f m in %.2f s)", s.t, d2, jump, dt)
            if self._n_gated >= self.params.max_consecutive_gated:
                self.stats["track_reset"] += 1
                log.warning("track restarted at t=%.3f after %d rejected sightings", s.t, self._n_gated)
                self._start(s)
                self._last = s
                return "reset"
            return "gated"
        kf.predict(F=F, Q=Q)
        kf.update(z, R=R)
        self._t = float(s.t)
        self._record(F, Q)
        self._last = s
        self._n_gated = 0
        self.stats["accepted"] += 1
        return "accepted"

    # ------------------------------------------------------------------
    def _require(self) -> None:
        if self._kf is None:
            from ..errors import NotInitializedError

            raise NotInitializedError("PersonTrack: no sighting has been accepted yet")

    def state(self, t: float | None = None) -> TrackState:
        """The filtered state, predicted forward to ``t`` (seconds) when given (never backwards)."""
        self._require()
        kf = self._kf
        x, P = kf.x.copy(), kf.P.copy()
        if t is not None:
            t = float(t)
            if not math.isfinite(t):
                raise ValidationError(f"t must be finite, got {t!r}")
            dt = max(0.0, t - self._t)
            F, Q = _transition(dt, self.params.accel_noise_m2_s3)
            x, P = F @ x, F @ P @ F.T + Q
        else:
            t = self._t
        return TrackState(float(t), x[:2], x[2:], P)

    def filtered(self) -> list[TrackState]:
        """Filtered states at the accepted sightings since the track (re)started."""
        return [TrackState(t, x[:2].copy(), x[2:].copy(), P.copy())
                for t, x, P in zip(self._hist_t, self._hist_x, self._hist_P)]

    def smoothed(self) -> list[TrackState]:
        """Rauch–Tung–Striebel smoothed states at the accepted sightings since the track (re)started."""
        self._require()
        Xs, Ps = np.array(self._hist_x), np.array(self._hist_P)
        if len(Xs) == 1:
            return self.filtered()
        xs, Ps_s, _, _ = self._kf.rts_smoother(Xs, Ps, Fs=list(self._hist_F), Qs=list(self._hist_Q))
        return [TrackState(t, x[:2].copy(), x[2:].copy(), P.copy()) for t, x, P in zip(self._hist_t, xs, Ps_s)]
