"""Online tracking of the current stack instance with a particle filter (paper §V-B).

A particle is a hypothesis (instance k, its target s*, switch time t₀, effector features at the
switch y₀, gain λ). Between switches the effectors approach the target exponentially,

    ŷ(t) = s* + (y₀ − s*) e^{−λ(t − t₀)},

so an observation y(t) (the effectors in the root frame) weighs a particle by the Gaussian
likelihood of y − ŷ with the observation noise. At every frame a particle switches with the
hazard dt / (mean instance duration): it draws its next instance from the sequence model's
transition matrix, a target from that instance's emission N(μ_k, Σ_k), takes t₀ = t,
y₀ = y(t) and a fresh gain. The target is part of the state because instances do not all
aim at their mean: a particle stuck with the mean would lose, frame after frame, to every
newly switched one. Resampling is filterpy's systematic resampling when the effective sample
size falls below half, followed by a small jitter of the targets. The instance posterior at a
frame is the weight of the particles in each instance; the targets' weighted mean is the
tracked target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.monte_carlo import systematic_resample

from sotseq.identification import IdentificationContext
from sotseq.sequences.segmentation import _root_frame
from sotseq.sequences.sequence_model import SequenceModel

JITTER = 0.002  # [m] roughening of the targets after resampling


@dataclass(frozen=True)
class TrackingResult:
    """Per-frame instance posteriors ``(T, N)`` and MAP labels of a tracked motion."""

    times: np.ndarray
    posteriors: np.ndarray
    labels: tuple[str, ...]

    def map_labels(self) -> list[str]:
        return [self.labels[k] for k in np.argmax(self.posteriors, axis=1)]


class InstanceParticleFilter:
    """Tracks the current instance of a sequence model from a stream of frames.

    Args:
        model: the trained sequence model (states, transitions, target means and spreads).
        particles: number of particles.
        mean_duration: [s] expected instance duration (sets the switch hazard).
        gain_range: [1/s] gains drawn at a switch.
        observation_std: [m] noise of the effector observations.
        seed: random seed.
    """

    def __init__(
        self,
        model: SequenceModel,
        particles: int = 500,
        mean_duration: float = 0.8,
        gain_range: tuple[float, float] = (3.0, 10.0),
        observation_std: float = 0.01,
        seed: int = 0,
    ) -> None:
        self.model = model
        self.n = particles
        self.mean_duration = mean_duration
        self.gain_range = gain_range
        self.observation_std = observation_std
        self.rng = np.random.default_rng(seed)
        self._started = False

    def _targets(self, states: np.ndarray) -> np.ndarray:
        means = self.model.means[states]
        chol = np.linalg.cholesky(self.model.covariances[states])
        return means + (chol @ self.rng.standard_normal(means.shape)[..., None])[..., 0]

    def _start(self, t: float, y: np.ndarray) -> None:
        self.state = self.rng.choice(self.model.n_states, size=self.n, p=self.model.startprob)
        self.target = self._targets(self.state)
        self.t0 = np.full(self.n, t)
        self.y0 = np.tile(y, (self.n, 1))
        self.gain = self.rng.uniform(*self.gain_range, self.n)
        self.weights = np.full(self.n, 1.0 / self.n)
        self._started = True

    def _resample(self) -> np.ndarray:
        """filterpy's systematic resampling; it draws its offset from numpy's global generator,
        which is seeded from ours for the call (and restored), so runs stay reproducible."""
        saved = np.random.get_state()
        np.random.seed(int(self.rng.integers(2**32)))
        try:
            return np.asarray(systematic_resample(self.weights))
        finally:
            np.random.set_state(saved)

    def step(self, t: float, y: np.ndarray, dt: float) -> np.ndarray:
        """Advance to time ``t`` [s] with observation ``y`` ``(d,)``; the instance posterior."""
        if not self._started:
            self._start(t, y)
        else:
            switch = self.rng.random(self.n) < dt / self.mean_duration
            if switch.any():
                cumulative = np.cumsum(self.model.transmat[self.state[switch]], axis=1)
                draws = self.rng.random((int(switch.sum()), 1))
                self.state[switch] = np.minimum(
                    (draws > cumulative).sum(axis=1), self.model.n_states - 1
                )
                self.target[switch] = self._targets(self.state[switch])
                self.t0[switch] = t
                self.y0[switch] = y
                self.gain[switch] = self.rng.uniform(*self.gain_range, int(switch.sum()))
        decay = np.exp(-self.gain * (t - self.t0))[:, None]
        predicted = self.target + (self.y0 - self.target) * decay
        log_likelihood = -0.5 * np.sum((y - predicted) ** 2, axis=1) / self.observation_std**2
        log_weights = np.log(self.weights + 1e-300) + log_likelihood
        log_weights -= log_weights.max()
        self.weights = np.exp(log_weights)
        self.weights /= self.weights.sum()
        if 1.0 / np.sum(self.weights**2) < self.n / 2:
            index = self._resample()
            self.state, self.t0 = self.state[index], self.t0[index]
            self.y0, self.gain = self.y0[index], self.gain[index]
            self.target = self.target[index] + self.rng.normal(0.0, JITTER, self.target.shape)
            self.weights = np.full(self.n, 1.0 / self.n)
        return np.bincount(self.state, weights=self.weights, minlength=self.model.n_states)

    def track(self, context: IdentificationContext) -> TrackingResult:
        """Run over a whole motion frame by frame (each step sees that frame only)."""
        self.model.check_effectors(context.library)
        dt = context.dt
        posteriors = []
        for k in range(context.motion.n_frames):
            origin, rotation = _root_frame(context, k)
            y = np.concatenate(
                [
                    rotation.T @ (context.sweep.features[e][k][:3] - origin)
                    for e in self.model.effectors
                ]
            )
            posteriors.append(self.step(k * dt, y, dt))
        return TrackingResult(
            times=context.sweep.times, posteriors=np.array(posteriors), labels=self.model.labels
        )
