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
from scipy.optimize import least_squares, minimize_scalar
from scipy.spatial.transform import Rotation

from sotseq.tasks.rotations import so3_log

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
        details: the model's named parameters (second-order: kp, kd, zeta; minimum-jerk:
            t0…t3, K1…K3; ``body-log``: the target's rotation vector target_rotation_x/y/z).
        convention: the error convention fitted (``world``: the feature itself;
            ``body-log``: :class:`FrameLogExponentialModel`, ``start`` is then e(t₀)).
    """

    model: str
    target: np.ndarray
    gain: float
    start: np.ndarray
    residual_rms: float
    amplitude_rms: float
    r2: float
    parameters: np.ndarray = field(repr=False)
    details: dict[str, float] = field(default_factory=dict)
    convention: str = "world"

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


def _linear_fit(basis: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """Least squares of y ``(T, d)`` on the columns of ``basis`` ``(T, m)``: (SS_res, coefs)."""
    coefficients, *_ = np.linalg.lstsq(basis, y, rcond=None)
    residual = y - basis @ coefficients
    return float(np.sum(residual * residual)), coefficients


def _prepare(times: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    t = np.asarray(times, dtype=float) - float(times[0])
    y = np.asarray(values, dtype=float).reshape(len(t), -1)
    centred = y - y.mean(axis=0)
    return t, y, float(np.sum(centred * centred))


def _still(name: str, y: np.ndarray) -> TaskFit:
    mean = y.mean(axis=0)
    return TaskFit(name, mean, float("nan"), mean, 0.0, 0.0, float("nan"), mean)


def _fit_result(
    name: str,
    y: np.ndarray,
    cost: float,
    total: float,
    target: np.ndarray,
    gain: float,
    start: np.ndarray,
    parameters: np.ndarray,
    details: dict[str, float],
) -> TaskFit:
    n = y.size
    return TaskFit(
        model=name,
        target=target,
        gain=gain,
        start=start,
        residual_rms=float(np.sqrt(cost / n)),
        amplitude_rms=float(np.sqrt(total / n)),
        r2=1.0 - cost / total,
        parameters=parameters,
        details=details,
    )


class SecondOrderModel:
    """PD convergence, ë = −k_d ė − k_p e, as torque-level controllers (TSID) produce.

    With ω = √k_p and ζ = k_d / (2ω), one (ω, ζ) per task and per dimension

        s(t) = s* + e^{−ζωt} (A cos ω_d t + B sin ω_d t)      ζ < 1,  ω_d = ω√(1 − ζ²)
        s(t) = s* + (A + B t) e^{−ωt}                          ζ = 1 (critically damped)
        s(t) = s* + A e^{−r₁t} + B e^{−r₂t}                    ζ > 1,  r = ω(ζ ∓ √(ζ² − 1))

    linear in (s*, A, B) for fixed (ω, ζ): the fit is a variable projection over the two
    scalars, started from the best critically damped ω of a log-grid. Any initial velocity is
    allowed (a new target reached in motion). ``gain`` is ω; ``details`` holds k_p and k_d.
    """

    name = "second-order"

    def parameter_count(self, dim: int) -> int:
        return 3 * dim + 2

    @staticmethod
    def basis(t: np.ndarray, omega: float, zeta: float) -> np.ndarray:
        ones = np.ones_like(t)
        if abs(zeta - 1.0) < 1e-6:
            decay = np.exp(-omega * t)
            return np.column_stack([ones, decay, t * decay])
        if zeta < 1.0:
            damped = omega * np.sqrt(1.0 - zeta * zeta)
            decay = np.exp(-zeta * omega * t)
            return np.column_stack([ones, decay * np.cos(damped * t), decay * np.sin(damped * t)])
        root = omega * np.sqrt(zeta * zeta - 1.0)
        return np.column_stack(
            [ones, np.exp(-(zeta * omega - root) * t), np.exp(-(zeta * omega + root) * t)]
        )

    def fit(self, times: np.ndarray, values: np.ndarray) -> TaskFit:
        from scipy.optimize import minimize

        t, y, total = _prepare(times, values)
        if total <= 1e-24 * y.size or len(t) < 6:
            return _still(self.name, y)
        duration = max(float(t[-1]), 1e-9)

        def cost(x: np.ndarray) -> float:
            omega, zeta = float(np.exp(x[0])), float(np.clip(x[1], 0.05, 5.0))
            return _linear_fit(self.basis(t, omega, zeta), y)[0]

        grid = np.geomspace(MIN_GAIN_DURATIONS / duration, MAX_GAIN, GRID_POINTS)
        critical = [cost(np.array([np.log(w), 1.0])) for w in grid]
        best = float(np.log(grid[int(np.argmin(critical))]))
        result = minimize(
            cost,
            np.array([best, 1.0]),
            method="Nelder-Mead",
            options={"xatol": 1e-5, "fatol": 1e-12 * total, "maxiter": 400},
        )
        x = result.x if result.fun <= min(critical) else np.array([best, 1.0])
        omega, zeta = float(np.exp(x[0])), float(np.clip(x[1], 0.05, 5.0))
        residual, coefficients = _linear_fit(self.basis(t, omega, zeta), y)
        target = coefficients[0]
        return _fit_result(
            self.name,
            y,
            residual,
            total,
            target,
            omega,
            target + coefficients[1],
            np.concatenate([[omega, zeta], coefficients.ravel()]),
            {"kp": omega * omega, "kd": 2.0 * zeta * omega, "zeta": zeta},
        )

    def predict(self, fit: TaskFit, times: np.ndarray) -> np.ndarray:
        t = np.asarray(times, dtype=float) - float(times[0])
        omega, zeta = fit.parameters[:2]
        coefficients = fit.parameters[2:].reshape(3, -1)
        return self.basis(t, float(omega), float(zeta)) @ coefficients


def minimum_jerk_profile(
    t: np.ndarray, t0: float, t1: float, t2: float, ratio: float
) -> tuple[np.ndarray, dict[str, float]]:
    """Progress u(t) of the paper's four-stage jerk (eq. 10) from rest, scaled to end at 1.

    Jerk K₁ on [t0, t0+t1], K₂ = ratio·K₁ on the next t2, K₃ on the next t3, 0 after; t3 and
    K₃ solve zero velocity and acceleration at the end (the paper's two equations). Returns
    u ``(T,)`` and the stage durations and jerks (per unit of the displacement) — or raises
    ValueError when (t1, t2, ratio) admit no such stop.
    """
    jerk1, jerk2 = 1.0, ratio
    acceleration2 = jerk1 * t1 + jerk2 * t2
    velocity2 = jerk1 * t1 * t1 / 2 + jerk1 * t1 * t2 + jerk2 * t2 * t2 / 2
    if not (acceleration2 < 0 < velocity2):
        raise ValueError("these stages do not end at rest")
    t3 = -2.0 * velocity2 / acceleration2
    jerk3 = -acceleration2 / t3
    edges = np.array([0.0, t1, t1 + t2, t1 + t2 + t3])
    jerks = np.array([jerk1, jerk2, jerk3])
    # position, velocity, acceleration at the start of each stage
    state = [np.zeros(3)]
    for k in range(3):
        p, v, a = state[-1]
        h = edges[k + 1] - edges[k]
        state.append(
            np.array(
                [
                    p + v * h + a * h * h / 2 + jerks[k] * h**3 / 6,
                    v + a * h + jerks[k] * h * h / 2,
                    a + jerks[k] * h,
                ]
            )
        )
    total = state[-1][0]
    tau = np.clip(np.asarray(t, dtype=float) - t0, 0.0, edges[-1])
    stage = np.clip(np.searchsorted(edges, tau, side="right") - 1, 0, 2)
    h = tau - edges[stage]
    start = np.array(state[:3])[stage]
    u = start[:, 0] + start[:, 1] * h + start[:, 2] * h * h / 2 + jerks[stage] * h**3 / 6
    details = {
        "t0": t0,
        "t1": t1,
        "t2": t2,
        "t3": float(t3),
        "K1": float(1.0 / total),
        "K2": float(ratio / total),
        "K3": float(jerk3 / total),
    }
    return u / total, details


class MinimumJerkModel:
    """Point-to-point motion with the paper's four-stage jerk (eqs. 10–11), human-like.

    s(t) = s₀ + (s* − s₀) u(t), u the :func:`minimum_jerk_profile` from rest at t0 to rest at
    t0 + t1 + t2 + t3. The paper fits x = [t1, t2, K1, K2] with a penalty K1² + K2² keeping
    the jerks reasonable; here the displacement s* − s₀ is a linear parameter (variable
    projection) and the jerk scale follows from it, so the shape parameters are (t0, t1, t2,
    K2/K1) only, with no penalty to tune. First guess: onset and end where the speed along the
    displacement crosses 5 % of its peak, stages in the symmetric ratio 1 : 2 : 1.
    ``gain`` is nan (the model has none); ``details`` holds t0…t3 [s] and K1…K3 [1/s³ per unit
    of displacement].
    """

    name = "minimum-jerk"

    def parameter_count(self, dim: int) -> int:
        return 2 * dim + 4

    @staticmethod
    def _shape(x: np.ndarray) -> tuple[float, float, float, float]:
        """(t0, t1, t2, K2/K1) from the unconstrained-ish vector (t0, ln t1, ln t2, f ∈ (0, 1))."""
        t1, t2 = float(np.exp(x[1])), float(np.exp(x[2]))
        high, low = -t1 / t2, -(t1 * t1 + 2 * t1 * t2) / (t2 * t2)  # ratio ∈ (low, high)
        return float(x[0]), t1, t2, high + float(x[3]) * (low - high)

    def _guess(self, t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
        direction = y[-1] - y[0]
        norm = float(np.linalg.norm(direction))
        if norm > 0:
            path = (y - y[0]) @ (direction / norm)
        else:  # out and back: along the coordinate that moves most
            widest = int(np.argmax(np.ptp(y, axis=0)))
            path = y[:, widest] - y[0, widest]
        speed = np.abs(np.gradient(path, t))
        moving = np.flatnonzero(speed > 0.05 * speed.max())
        if moving.size == 0:
            return float(t[0]), float(t[-1] - t[0])
        start, end = float(t[moving[0]]), float(t[moving[-1]])
        return start, max(end - start, 4 * (t[1] - t[0]))

    def fit(self, times: np.ndarray, values: np.ndarray) -> TaskFit:
        from scipy.optimize import least_squares

        t, y, total = _prepare(times, values)
        if total <= 1e-24 * y.size or len(t) < 8:
            return _still(self.name, y)
        step = float(t[1] - t[0])

        def residual(x: np.ndarray) -> np.ndarray:
            try:
                u, _ = minimum_jerk_profile(t, *self._shape(x))
            except ValueError:
                return np.full(y.size, np.sqrt(total))
            basis = np.column_stack([np.ones_like(u), u])
            coefficients, *_ = np.linalg.lstsq(basis, y, rcond=None)
            return (y - basis @ coefficients).ravel()

        onset, span = self._guess(t, y)
        lower = np.array([float(t[0]) - span, np.log(step), np.log(step), 0.02])
        upper = np.array([float(t[-1]), np.log(4 * t[-1] + step), np.log(4 * t[-1] + step), 0.98])
        best = None
        for f in (2 / 3, 0.4, 0.85):
            x0 = np.clip(np.array([onset, np.log(span / 4), np.log(span / 2), f]), lower, upper)
            result = least_squares(residual, x0, bounds=(lower, upper), x_scale="jac", max_nfev=300)
            if best is None or result.cost < best.cost:
                best = result
        assert best is not None
        shape = self._shape(best.x)
        u, details = minimum_jerk_profile(t, *shape)
        basis = np.column_stack([np.ones_like(u), u])
        cost, coefficients = _linear_fit(basis, y)
        start, displacement = coefficients
        details = {**details, "t0": details["t0"] + float(times[0])}
        return _fit_result(
            self.name,
            y,
            cost,
            total,
            start + displacement,
            float("nan"),
            start,
            np.concatenate([best.x, coefficients.ravel()]),
            details,
        )

    def predict(self, fit: TaskFit, times: np.ndarray) -> np.ndarray:
        t = np.asarray(times, dtype=float) - float(times[0])
        u, _ = minimum_jerk_profile(t, *self._shape(fit.parameters[:4]))
        return fit.start + np.outer(u, fit.target - fit.start)


PROGRESS_PARAMETERS = 6  # the path model's progress law: 4 shape parameters, σ(t₀), Δσ


class MinimumJerkPathModel:
    """Minimum jerk *along the observed path*: the timing law of a curved human reach.

    Straight-line minimum jerk (:class:`MinimumJerkModel`) predicts straight hand paths; real
    reaches (raising a hand overhead) curve. Smoothness maximised along a given path
    (Todorov & Jordan, J. Neurophysiol. 1998) predicts the speed along it instead: the
    distance travelled along the path, σ(t), follows the minimum-jerk profile. The fit is the
    1-D :class:`MinimumJerkModel` on σ(t); the position predicted at t is the path's point at
    the fitted σ(t), so ``r2`` is over positions, and ``details["r2_progress"]`` over σ.

    The path is the trajectory itself, so this model fits smooth task-space trajectories
    (motion capture), not noisy ones whose length noise inflates; identification uses it only
    when asked (``IdentificationSettings(model="minimum-jerk-path")``, the motion-capture
    preset), never on its own (``auto`` does not try it). The fit keeps the path: its
    ``parameters`` are the progress law's six, then the observed path ``(T, d)`` flattened, so
    :meth:`predict` needs nothing else.
    """

    name = "minimum-jerk-path"

    def parameter_count(self, dim: int) -> int:
        return 6

    @staticmethod
    def _arc_length(y: np.ndarray) -> np.ndarray:
        steps = np.linalg.norm(np.diff(y, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])

    def fit(self, times: np.ndarray, values: np.ndarray) -> TaskFit:
        t, y, total = _prepare(times, values)
        arc = self._arc_length(y)
        if total <= 1e-24 * y.size or len(t) < 8 or arc[-1] <= 0:
            return _still(self.name, y)
        progress = TASK_MODELS["minimum-jerk"].fit(times, arc[:, None])
        predicted = self._along(y, arc, TASK_MODELS["minimum-jerk"].predict(progress, times)[:, 0])
        residual = y - predicted
        cost = float(np.sum(residual * residual))
        details = {
            **progress.details,
            "path_length": float(arc[-1]),
            "sigma_start": float(progress.start[0]),
            "sigma_end": float(progress.target[0]),
            "r2_progress": progress.r2,
        }
        parameters = np.concatenate([progress.parameters, y.ravel()])
        return _fit_result(
            self.name, y, cost, total, y[-1], float("nan"), y[0], parameters, details
        )

    def predict(self, fit: TaskFit, times: np.ndarray) -> np.ndarray:
        """The positions ``(T, d)`` the fit predicts at ``times`` on the path it kept."""
        if "sigma_end" not in fit.details:  # a still trajectory: it stays where it is
            return np.tile(fit.target, (len(times), 1))
        path = fit.parameters[PROGRESS_PARAMETERS:].reshape(-1, fit.target.size)
        return self._along(path, self._arc_length(path), self.progress(fit, times))

    @staticmethod
    def _along(y: np.ndarray, arc: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        clipped = np.clip(sigma, 0.0, arc[-1])
        return np.column_stack([np.interp(clipped, arc, y[:, k]) for k in range(y.shape[1])])

    def progress(self, fit: TaskFit, times: np.ndarray) -> np.ndarray:
        """σ(t), the fitted distance along the path at ``times`` ``(T,)``."""
        end, start = np.array([fit.details["sigma_end"]]), np.array([fit.details["sigma_start"]])
        shape = fit.parameters[:PROGRESS_PARAMETERS]
        law = TaskFit("minimum-jerk", end, float("nan"), start, 0.0, 0.0, 0.0, shape)
        return TASK_MODELS["minimum-jerk"].predict(law, times)[:, 0]

    def predict_along(self, fit: TaskFit, times: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The positions the fit predicts at ``times`` on the path ``values`` it was fitted to."""
        y = np.asarray(values, dtype=float).reshape(len(times), -1)
        return self._along(y, self._arc_length(y), self.progress(fit, times))


def information_criterion(fit: TaskFit, parameters: int, samples: int) -> float:
    """BIC of a fit with k ``parameters``: n ln(SS_res / n) + k ln n, n the *effective*
    number of samples.

    Smoothed trajectories have correlated residuals; ``samples`` should count independent
    ones (frames / filter window, times the dimension), or any extra parameter "explains"
    noise and wins. A floor on SS_res keeps exact fits comparable.
    """
    n = max(samples, 2)
    mean_square = max(fit.residual_rms**2, 1e-18 * max(fit.amplitude_rms**2, 1e-300))
    return n * np.log(mean_square) + parameters * np.log(n)


ADEQUATE_CHI = 2.0  # an exponential fit this close to its expected residual is kept as it is


class SelectingModel:
    """Chooses among ``models`` (simplest first) per trajectory: the task model of a candidate.

    The first model (the exponential) is kept when its residual is within ``ADEQUATE_CHI`` of
    what ``noise`` and the model ``tolerance`` explain — the common case on robots, at the
    cost of one fit. Otherwise every model is fitted and the lowest
    :func:`information_criterion` wins, so a richer model must earn its parameters.
    ``correlation``: frames per independent sample (the velocity filter window).
    """

    name = "auto"

    def __init__(self, models: list[TaskModel], correlation: float = 1.0) -> None:
        self.models = models
        self.correlation = max(correlation, 1.0)

    def parameter_count(self, dim: int) -> int:
        return max(m.parameter_count(dim) for m in self.models)

    def fit(
        self,
        times: np.ndarray,
        values: np.ndarray,
        noise: float | None = None,
        tolerance: float = 0.01,
    ) -> TaskFit:
        y = np.asarray(values, dtype=float).reshape(len(times), -1)
        first = self.models[0].fit(times, y)
        if first.amplitude_rms == 0:
            return first
        if noise is not None:
            expected = np.hypot(noise, tolerance * first.amplitude_rms)
            if expected > 0 and first.residual_rms <= ADEQUATE_CHI * expected:
                return first
        samples = round(y.size / self.correlation)
        dim = y.shape[1]
        scored = [
            (information_criterion(first, self.models[0].parameter_count(dim), samples), first)
        ]
        for model in self.models[1:]:
            fit = model.fit(times, y)
            if fit.amplitude_rms == 0:  # too few samples for this model: it did not fit
                continue
            scored.append((information_criterion(fit, model.parameter_count(dim), samples), fit))
        return min(scored, key=lambda pair: pair[0])[1]

    def predict(self, fit: TaskFit, times: np.ndarray) -> np.ndarray:
        return TASK_MODELS[fit.model].predict(fit, times)


TASK_MODELS: dict[str, TaskModel] = {
    "exponential": ExponentialDecayModel(),
    "second-order": SecondOrderModel(),
    "minimum-jerk": MinimumJerkModel(),
    "minimum-jerk-path": MinimumJerkPathModel(),
}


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


def body_log_translation(
    target_position: np.ndarray,
    target_rotation: np.ndarray,
    positions: np.ndarray,
    rotations: np.ndarray,
) -> np.ndarray:
    """The translation part of log₆(T(t)⁻¹ T*) ``(T, 3)``: pink's (and mink's) ``FrameTask``
    error, the body-frame twist from the frame T(t) = (R(t), p(t)) to the target T* = (R*, p*).

    With M = T⁻¹T* = (RᵀR*, Rᵀ(p* − p)) and ω = log₃(RᵀR*), θ = ‖ω‖, the translation of log₆ M
    is V⁻¹(ω) Rᵀ(p* − p), V⁻¹ = I − ½[ω]× + (1 − θ sin θ / (2(1 − cos θ)))/θ² [ω]×²
    (positions ``(T, 3)``, rotations ``(T, 3, 3)``).
    """
    relative = np.einsum("tji,jk->tik", rotations, target_rotation)
    omega = so3_log(relative)
    local = np.einsum("tji,tj->ti", rotations, target_position - positions)
    theta = np.linalg.norm(omega, axis=-1)
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    coefficient = np.where(
        small,
        1.0 / 12.0 + theta**2 / 720.0,
        (1.0 - safe * np.sin(safe) / (2.0 * (1.0 - np.cos(safe)))) / safe**2,
    )
    cross = np.cross(omega, local)
    return local - 0.5 * cross + coefficient[:, None] * np.cross(omega, cross)


class FrameLogExponentialModel:
    """A frame position task under the ``body-log`` convention (pink's, mink's ``FrameTask``
    with no orientation cost): e(t) = e(t₀) e^{−λ(t − t₀)}, e the translation of
    log₆(T(t)⁻¹T*) (:func:`body_log_translation`).

    The unknowns are the target pose T* = (R*, p*) and λ; e(t₀) is linear once they are fixed
    (variable projection). Started from the world-aligned exponential's target and gain and
    R* = R(t₀), refined by least squares. Residuals are in metres, like the world fit's, so
    both are judged against the same feature noise. p* is where the frame converges (e = 0 ⇔
    p = p*); R* shows only through the bow of the path, and is reported, not judged.
    """

    name = "exponential"

    def parameter_count(self, dim: int) -> int:
        return 3 * dim + 1  # p*, R*, e(t₀) and λ

    def fit(
        self, times: np.ndarray, positions: np.ndarray, rotations: np.ndarray, world: TaskFit
    ) -> TaskFit:
        t = np.asarray(times, dtype=float) - float(times[0])

        def error_and_decay(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            rotation = Rotation.from_rotvec(x[3:6]).as_matrix()
            error = body_log_translation(x[:3], rotation, positions, rotations)
            decay = np.exp(-np.exp(x[6]) * t)
            start = decay @ error / max(float(decay @ decay), 1e-300)
            return error, decay, start

        def residual(x: np.ndarray) -> np.ndarray:
            error, decay, start = error_and_decay(x)
            return (error - decay[:, None] * start).ravel()

        gain0 = world.gain if np.isfinite(world.gain) and world.gain > 0 else 1.0
        x0 = np.concatenate(
            [world.target, Rotation.from_matrix(rotations[0]).as_rotvec(), [np.log(gain0)]]
        )
        scale = np.array([0.05, 0.05, 0.05, 0.3, 0.3, 0.3, 0.3])
        result = least_squares(residual, x0, max_nfev=100, x_scale=scale)
        error, _, start = error_and_decay(result.x)
        centred = error - error.mean(axis=0)
        cost, total, n = float(np.sum(result.fun**2)), float(np.sum(centred * centred)), error.size
        return TaskFit(
            model=self.name,
            target=result.x[:3].copy(),
            gain=float(np.exp(result.x[6])),
            start=start,
            residual_rms=float(np.sqrt(cost / n)),
            amplitude_rms=float(np.sqrt(total / n)),
            r2=1.0 - cost / total if total > 0 else float("nan"),
            parameters=result.x,
            details=dict(
                zip(
                    ("target_rotation_x", "target_rotation_y", "target_rotation_z"),
                    (float(v) for v in result.x[3:6]),
                    strict=True,
                )
            ),
            convention="body-log",
        )

    def predict_error(self, fit: TaskFit, times: np.ndarray) -> np.ndarray:
        """e(t) = e(t₀) e^{−λ(t − t₀)} ``(T, 3)``."""
        t = np.asarray(times, dtype=float) - float(times[0])
        return np.exp(-fit.gain * t)[:, None] * fit.start[None, :]


def target_rotation(fit: TaskFit) -> np.ndarray:
    """R* ``(3, 3)`` of a ``body-log`` fit."""
    return Rotation.from_rotvec(
        [fit.details[f"target_rotation_{axis}"] for axis in "xyz"]
    ).as_matrix()
