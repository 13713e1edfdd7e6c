"""Task models fitted to feature trajectories (paper §III-C/D).

A task model predicts a feature trajectory s(t) ``(T, d)`` from a few parameters. The
exponential decay of a velocity-resolved task, ė = −λe, gives per dimension

    s_d(t) = s*_d + (s_d(0) − s*_d) e^{−λ t}        (paper eq. 6, one gain λ shared by the task)

For a fixed λ the model is linear in (s*_d, s_d(0) − s*_d), so the fit is a variable-projection
least-squares problem in the single scalar λ: its cost is bounded (a coarse log-grid, the
paper's analytic first guess, then a bounded scalar refinement), whatever the trajectory — a
candidate that is not exponential just ends with a poor fit, never with runaway iterations.

The analytic first guess (paper eqs. 7–9) takes three samples p₁, p₂, p₃ at t_k = k Δt. With
equally spaced samples (k₂ − k₁ = k₃ − k₂) the polynomial of eq. 7 reduces to
(p₃ − x₃)(p₁ − x₃) = (p₂ − x₃)², so x₃ = (p₁p₃ − p₂²)/(p₁ + p₃ − 2p₂), then
x₂ = −ln((p₂ − x₃)/(p₁ − x₃))/(t₂ − t₁) (eq. 8) and x₁ = (p₁ − x₃) e^{x₂ t₁} (eqs. 8–9).

Models are pluggable: a class with ``name``, ``parameter_count(d)``, ``fit`` and ``predict``,
registered in :data:`TASK_MODELS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.optimize import minimize_scalar

MIN_GAIN_DURATIONS = 0.5  # the smallest gain fitted is this many inverse window durations
MAX_GAIN = 100.0  # [1/s]
GRID_POINTS = 24


@dataclass(frozen=True)
class TaskFit:
    """A task model fitted to a feature trajectory.

    Attributes:
        model: the model's name (``exponential``…).
        target: s* ``(d,)``, the value the trajectory converges to.
        gain: λ [1/s] (nan when the trajectory does not move).
        start: the model's s(t₀) ``(d,)``.
        residual_rms: RMS of the residual over samples and dimensions [feature units].
        amplitude_rms: RMS of the trajectory about its mean (same units).
        r2: coefficient of determination 1 − SS_res/SS_tot (nan without motion).
        parameters: the model's own parameter vector.
    """

    model: str
    target: np.ndarray
    gain: float
    start: np.ndarray
    residual_rms: float
    amplitude_rms: float
    r2: float
    parameters: np.ndarray = field(repr=False)

    @property
    def relative_residual(self) -> float:
        """√(SS_res / SS_tot): 0 for a perfect fit, 1 for a constant model (inf if still)."""
        if self.amplitude_rms == 0:
            return float("inf")
        return self.residual_rms / self.amplitude_rms


class TaskModel(Protocol):
    """What identification needs of a task model."""

    name: str

    def parameter_count(self, dim: int) -> int: ...

    def fit(self, times: np.ndarray, values: np.ndarray) -> TaskFit: ...

    def predict(self, fit: TaskFit, times: np.ndarray) -> np.ndarray: ...


def exponential_first_guess(
    times: np.ndarray, values: np.ndarray
) -> tuple[float, float, float] | None:
    """(x₁, x₂, x₃) of p(t) = x₁ e^{−x₂ t} + x₃ from three equally spaced samples (eqs. 7–9).

    ``times`` and ``values`` are the three samples ``(3,)``. None when the samples admit no
    decaying exponential (collinear, or not monotonically converging).
    """
    (t1, t2, t3), (p1, p2, p3) = times, values
    if not np.isclose(t2 - t1, t3 - t2):
        raise ValueError("the closed form needs equally spaced samples")
    curvature = p1 + p3 - 2.0 * p2
    if abs(curvature) < 1e-12 * max(1.0, abs(p1), abs(p3)):
        return None
    x3 = (p1 * p3 - p2 * p2) / curvature
    ratio = (p2 - x3) / (p1 - x3) if p1 != x3 else np.nan
    if not np.isfinite(ratio) or not 0.0 < ratio < 1.0:
        return None
    x2 = -np.log(ratio) / (t2 - t1)
    x1 = (p1 - x3) * np.exp(x2 * t1)
    return float(x1), float(x2), float(x3)


class ExponentialDecayModel:
    """s(t) = s* + (s(t₀) − s*) e^{−λ(t − t₀)} with one λ per task (see module doc)."""

    name = "exponential"

    def parameter_count(self, dim: int) -> int:
        return 2 * dim + 1

    def _cost(self, t: np.ndarray, y: np.ndarray, gain: float) -> tuple[float, np.ndarray]:
        """Least squares of y ≈ a + b e^{−λt} for fixed λ (2×2 normal equations, per dim)."""
        e = np.exp(-gain * t)
        n, se, see = float(len(t)), float(e.sum()), float(e @ e)
        sy, sey = y.sum(axis=0), e @ y
        det = n * see - se * se
        if det <= 1e-12 * n * max(see, 1e-300):  # e ≈ constant: the basis is degenerate
            a, b = y.mean(axis=0), np.zeros(y.shape[1])
        else:
            a = (see * sy - se * sey) / det
            b = (n * sey - se * sy) / det
        residual = y - a - np.outer(e, b)
        return float(np.sum(residual * residual)), np.vstack([a, b])

    @staticmethod
    def _grid_costs(t: np.ndarray, y: np.ndarray, gains: np.ndarray) -> np.ndarray:
        """The cost of :meth:`_cost` for every gain of a grid at once: ``(G,)``."""
        e = np.exp(-np.outer(gains, t))  # (G, T)
        n = float(len(t))
        se, see = e.sum(axis=1), np.einsum("gt,gt->g", e, e)
        sy, sey = y.sum(axis=0), e @ y  # (d,), (G, d)
        det = n * see - se * se
        safe = np.where(det > 1e-12 * n * np.maximum(see, 1e-300), det, np.inf)
        a = (see[:, None] * sy - se[:, None] * sey) / safe[:, None]
        b = (n * sey - se[:, None] * sy) / safe[:, None]
        # Σ (y − a − b e)² expanded, so no (G, T, d) array is formed
        yy = float(np.sum(y * y))
        cost = (
            yy
            + n * np.sum(a * a, axis=1)
            + see * np.sum(b * b, axis=1)
            - 2 * np.sum(a * sy, axis=1)
            - 2 * np.sum(b * sey, axis=1)
            + 2 * se * np.sum(a * b, axis=1)
        )
        constant = float(np.sum((y - y.mean(axis=0)) ** 2))
        return np.where(np.isfinite(safe), np.maximum(cost, 0.0), constant)

    def first_guess(self, t: np.ndarray, y: np.ndarray) -> float | None:
        """λ from the paper's three-point closed form on the dimension that moves most."""
        d = int(np.argmax(np.ptp(y, axis=0)))
        k = np.array([0, (len(t) - 1) // 4, 2 * ((len(t) - 1) // 4)])
        if k[1] == 0:
            return None
        guess = exponential_first_guess(t[k], y[k, d])
        return None if guess is None else guess[1]

    def fit(self, times: np.ndarray, values: np.ndarray) -> TaskFit:
        """Least-squares fit on ``values`` ``(T, d)`` sampled at ``times`` ``(T,)`` [s]."""
        t = np.asarray(times, dtype=float) - float(times[0])
        y = np.asarray(values, dtype=float).reshape(len(t), -1)
        centred = y - y.mean(axis=0)
        total = float(np.sum(centred * centred))
        n = y.size
        if total <= 1e-24 * n or len(t) < 4:
            mean = y.mean(axis=0)
            return TaskFit(self.name, mean, float("nan"), mean, 0.0, 0.0, float("nan"), mean)
        duration = max(float(t[-1]), 1e-9)
        low, high = MIN_GAIN_DURATIONS / duration, MAX_GAIN
        grid = list(np.geomspace(low, high, GRID_POINTS))
        guess = self.first_guess(t, y)
        if guess is not None and low < guess < high:
            grid.append(guess)
        costs = self._grid_costs(t, y, np.array(grid))
        best = int(np.argmin(costs))
        log_grid = np.log(np.sort(grid))
        centre = np.log(grid[best])
        below = log_grid[log_grid < centre]
        above = log_grid[log_grid > centre]
        bracket = (below[-1] if below.size else centre, above[0] if above.size else centre)
        if bracket[0] < bracket[1]:
            result = minimize_scalar(
                lambda s: float(self._grid_costs(t, y, np.exp(np.array([s])))[0]),
                bounds=bracket,
                method="bounded",
                options={"xatol": 1e-4, "maxiter": 40},
            )
            gain = float(np.exp(result.x)) if result.fun <= costs[best] else grid[best]
        else:
            gain = grid[best]
        cost, (target, amplitude) = self._cost(t, y, gain)
        return TaskFit(
            model=self.name,
            target=target,
            gain=gain,
            start=target + amplitude,
            residual_rms=float(np.sqrt(cost / n)),
            amplitude_rms=float(np.sqrt(total / n)),
            r2=1.0 - cost / total,
            parameters=np.concatenate([[gain], target, amplitude]),
        )

    def predict(self, fit: TaskFit, times: np.ndarray) -> np.ndarray:
        t = np.asarray(times, dtype=float) - float(times[0])
        decay = np.exp(-fit.gain * t)[:, None]
        return fit.target + (fit.start - fit.target) * decay


TASK_MODELS: dict[str, TaskModel] = {"exponential": ExponentialDecayModel()}


def fit_exponential_decay(times: np.ndarray, values: np.ndarray) -> TaskFit:
    """Fit the exponential-decay task model (paper eq. 6) to ``values`` ``(T, d)``."""
    return TASK_MODELS["exponential"].fit(times, values)


def gaze_image_error(points: np.ndarray, origins: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Image-plane error (c_y/c_x, c_z/c_x) of a point ``(3,)`` seen from frames over time.

    ``origins`` ``(T, 3)``, ``rotations`` ``(T, 3, 3)``; c = Rᵀ(p − o). Returns ``(T, 2)``.
    """
    c = np.einsum("tji,tj->ti", rotations, points - origins)
    depth = np.maximum(c[:, :1], 1e-3)
    return c[:, 1:] / depth


class GazeExponentialModel:
    """Gaze decaying exponentially in the image plane: e(t) = e(t₀) e^{−λ(t − t₀)}.

    The gaze controller drives e = (c_y/c_x, c_z/c_x), the target point p* seen from the head,
    to zero. The unknowns are p* and λ; p* is parametrised as o_T + ρ d(α, β), a direction
    about the final gaze axis and a depth ρ, fitted by least squares from the final axis at
    ρ = 2 m. The depth is only observable through the head's translation (parallax).
    """

    name = "exponential"

    def fit(
        self,
        times: np.ndarray,
        origins: np.ndarray,
        rotations: np.ndarray,
        initial_gain: float,
    ) -> TaskFit:
        from scipy.optimize import least_squares

        t = np.asarray(times, dtype=float) - float(times[0])
        axis = rotations[-1][:, 0]
        helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(helper, axis)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)

        def point(x: np.ndarray) -> np.ndarray:
            direction = axis + x[0] * e1 + x[1] * e2
            return origins[-1] + np.exp(x[2]) * direction / np.linalg.norm(direction)

        def residual(x: np.ndarray) -> np.ndarray:
            error = gaze_image_error(point(x), origins, rotations)
            return (error - error[0] * np.exp(-np.exp(x[3]) * t)[:, None]).ravel()

        gain0 = initial_gain if np.isfinite(initial_gain) and initial_gain > 0 else 1.0
        x0 = np.array([0.0, 0.0, np.log(2.0), np.log(gain0)])
        result = least_squares(residual, x0, max_nfev=200, x_scale=np.array([0.1, 0.1, 1.0, 1.0]))
        target = point(result.x)
        error = gaze_image_error(target, origins, rotations)
        centred = error - error.mean(axis=0)
        cost = float(np.sum(result.fun**2))
        total = float(np.sum(centred * centred))
        n = error.size
        gain = float(np.exp(result.x[3]))
        return TaskFit(
            model=self.name,
            target=target,
            gain=gain,
            start=error[0],
            residual_rms=float(np.sqrt(cost / n)),
            amplitude_rms=float(np.sqrt(total / n)),
            r2=1.0 - cost / total if total > 0 else float("nan"),
            parameters=result.x,
        )
