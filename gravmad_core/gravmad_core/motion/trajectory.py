"""Time parameterisation of piecewise-linear joint paths under per-joint velocity and
acceleration limits (rad, rad/s, rad/s^2; arm joints only)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gravmad_core.motion.panda import ACCELERATION_LIMITS, VELOCITY_LIMITS

# Fraction of a joint's acceleration budget a bend may use as an instantaneous velocity change
# over one output sample; sharp bends force a near-stop, gentle ones (a Cartesian line solved by
# IK) are passed at speed.
_CORNER_ACCEL_FRACTION = 0.5
_COLLINEAR_TOL = 1e-9  # rad, distance of a waypoint from its neighbours' chord
_LIMIT_TOL = 1e-6  # relative slack on the sampled limits (float rounding)
_MAX_SLOWDOWN_ROUNDS = 20


@dataclass
class JointTrajectory:
    """Joint positions (M, 7) rad and velocities (M, 7) rad/s at times (M,) s from 0."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def duration(self) -> float:
        """Total time, s."""
        return float(self.times[-1])

    def sample(self, t: float) -> np.ndarray:
        """Position (7,) rad at time ``t`` s by linear interpolation, clamped to [0, duration]."""
        t = float(np.clip(t, 0.0, self.duration))
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1))
        if i == len(self.times) - 1:
            return self.positions[-1].copy()
        u = (t - self.times[i]) / (self.times[i + 1] - self.times[i])
        return (1.0 - u) * self.positions[i] + u * self.positions[i + 1]


def time_parameterize(
    path: np.ndarray,
    dt: float = 0.05,
    velocity_limits: np.ndarray = VELOCITY_LIMITS,
    acceleration_limits: np.ndarray = ACCELERATION_LIMITS,
    velocity_scale: float = 1.0,
) -> JointTrajectory:
    """Time the piecewise-linear path (N, 7) rad, sampled every ``dt`` s.

    Every sample lies on the path: motion runs along each straight segment with a
    trapezoidal speed profile (per-joint limits: rad/s, rad/s^2), speeds at waypoints are
    bounded by how sharply the path bends there (a sharp corner is a near-stop), and it starts
    and ends at rest at the path's endpoints. The result is slowed uniformly until the samples'
    finite-difference velocities and accelerations are within the limits, with the duration a
    whole number of samples. ``velocity_scale`` in (0, 1] scales the velocity limits.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or len(path) == 0:
        raise ValueError(f"path must be (N, dof) with N >= 1, got shape {path.shape}")
    if not 0.0 < velocity_scale <= 1.0:
        raise ValueError(f"velocity_scale must be in (0, 1], got {velocity_scale}")
    if dt <= 0.0:
        raise ValueError(f"dt must be positive, got {dt}")
    vmax = np.asarray(velocity_limits, dtype=float) * velocity_scale
    amax = np.asarray(acceleration_limits, dtype=float)

    points = _drop_redundant_points(path)
    if len(points) == 1:
        return JointTrajectory(np.zeros(1), points.copy(), np.zeros_like(points))
    profile = _SpeedProfile(points, vmax, amax, dt)

    # A bend's velocity change lands in one or two samples, on top of the tangential
    # acceleration; slowing time by a factor f scales velocities by 1/f and accelerations by
    # ~1/f^2, so a few rounds bring the samples within the limits.
    slow = 1.0
    for _ in range(_MAX_SLOWDOWN_ROUNDS):
        n = max(int(np.ceil(profile.duration * slow / dt - 1e-9)), 1)
        traj = profile.sample(n, dt)
        vel = np.abs(np.diff(traj.positions, axis=0)) / dt
        acc = np.abs(np.diff(traj.positions, 2, axis=0)) / dt**2
        excess = max(
            float(np.max(vel / vmax)),
            float(np.sqrt(np.max(acc / amax))) if len(acc) else 0.0,
        )
        if excess <= 1.0 + _LIMIT_TOL:
            return traj
        slow *= excess * 1.01
    raise RuntimeError(f"time parameterisation did not meet the limits (excess {excess:.3f})")


class _SpeedProfile:
    """Speed along the path's joint-space arc length s (rad) as constant-acceleration pieces."""

    def __init__(self, points: np.ndarray, vmax: np.ndarray, amax: np.ndarray, dt: float) -> None:
        deltas = np.diff(points, axis=0)
        lengths = np.linalg.norm(deltas, axis=1)
        self.points = points
        self.dirs = deltas / lengths[:, None]
        self.cum = np.concatenate([[0.0], np.cumsum(lengths)])
        abs_dirs = np.maximum(np.abs(self.dirs), 1e-12)
        seg_v = np.min(vmax / abs_dirs, axis=1)  # max ds/dt on each segment
        seg_a = np.min(amax / abs_dirs, axis=1)  # max d2s/dt2 on each segment

        # Speed cap at each waypoint: rest at both ends; in between, the bend's velocity jump
        # (speed x direction change) may use a fraction of one sample's acceleration budget.
        cap = np.zeros(len(points))
        turn = np.maximum(np.abs(np.diff(self.dirs, axis=0)), 1e-12)
        cap[1:-1] = np.minimum(
            np.min(_CORNER_ACCEL_FRACTION * amax * dt / turn, axis=1),
            np.minimum(seg_v[:-1], seg_v[1:]),
        )
        # Forward then backward pass: speeds reachable under each segment's acceleration.
        for i in range(len(lengths)):
            cap[i + 1] = min(cap[i + 1], np.sqrt(cap[i] ** 2 + 2.0 * seg_a[i] * lengths[i]))
        for i in reversed(range(len(lengths))):
            cap[i] = min(cap[i], np.sqrt(cap[i + 1] ** 2 + 2.0 * seg_a[i] * lengths[i]))

        # Per segment: accelerate from cap[i], cruise, decelerate to cap[i + 1].
        pieces = []  # (start time s, start arc length rad, start speed rad/s, accel rad/s^2)
        t = 0.0
        for i, length in enumerate(lengths):
            w0, w1, v, a = cap[i], cap[i + 1], seg_v[i], seg_a[i]
            peak = min(v, np.sqrt(a * length + 0.5 * (w0**2 + w1**2)))
            d_up = (peak**2 - w0**2) / (2.0 * a)
            d_cruise = max(length - d_up - (peak**2 - w1**2) / (2.0 * a), 0.0)
            s = self.cum[i]
            for duration, s_start, start_speed, accel in (
                ((peak - w0) / a, s, w0, a),
                (d_cruise / peak, s + d_up, peak, 0.0),
                ((peak - w1) / a, s + d_up + d_cruise, peak, -a),
            ):
                if duration > 0.0:
                    pieces.append((t, s_start, start_speed, accel))
                    t += duration
        self.pieces = np.array(pieces)
        self.duration = t

    def sample(self, n: int, dt: float) -> JointTrajectory:
        """n + 1 samples dt apart, the profile stretched to last exactly n * dt."""
        times = np.arange(n + 1) * dt
        k = self.duration / (n * dt)  # <= 1: time runs slower than the profile
        tau = times * k
        idx = np.clip(np.searchsorted(self.pieces[:, 0], tau, side="right") - 1, 0, None)
        t0, s0, v0, a = self.pieces[idx].T
        local = tau - t0
        s = np.clip(s0 + v0 * local + 0.5 * a * local**2, 0.0, self.cum[-1])
        speed = np.maximum(v0 + a * local, 0.0) * k
        seg = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.dirs) - 1)
        positions = self.points[seg] + self.dirs[seg] * (s - self.cum[seg])[:, None]
        velocities = self.dirs[seg] * speed[:, None]
        positions[0], positions[-1] = self.points[0], self.points[-1]
        velocities[0] = velocities[-1] = 0.0
        return JointTrajectory(times, positions, velocities)


def _drop_redundant_points(path: np.ndarray) -> np.ndarray:
    """Remove repeated waypoints and waypoints lying on their neighbours' straight segment, so
    densely interpolated straight segments are timed as one segment (no stop in between)."""
    keep = [path[0]]
    for q in path[1:]:
        if np.linalg.norm(q - keep[-1]) > _COLLINEAR_TOL:
            keep.append(q)
    if len(keep) < 3:
        return np.array(keep)
    out = [keep[0]]
    for i in range(1, len(keep) - 1):
        a, b, c = out[-1], keep[i], keep[i + 1]
        chord = c - a
        u = np.dot(b - a, chord) / np.dot(chord, chord)
        if not (0.0 < u < 1.0 and np.linalg.norm(a + u * chord - b) < _COLLINEAR_TOL):
            out.append(b)
    out.append(keep[-1])
    return np.array(out)
