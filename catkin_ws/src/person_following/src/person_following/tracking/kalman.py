"""Constant-velocity Kalman filter of a person's box in image space.

Stateless: every function takes a (mean, covariance) and returns a new one, so a
track owns its numbers and the filter can be tested with plain arrays.

State (8,): x, y, a, h, vx, vy, va, vh; x, y the box centre (px), a = w / h, h (px),
and their velocities per frame. Measurements are xyah (see boxes.py).

Noise scales with the box height: a person twice as near moves twice as many pixels
for the same step, so a fixed pixel noise would be wrong at one range or the other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NDIM = 4  # x, y, a, h
# Aspect noise is in aspect units, not pixels, so it does not scale with height.
ASPECT_POSITION_STD = 1e-2
ASPECT_VELOCITY_STD = 1e-5
ASPECT_MEASUREMENT_STD = 1e-1


@dataclass(frozen=True)
class KalmanConfig:
    """Noise, as fractions of the box height per frame (dimensionless)."""

    position_std: float = 1.0 / 20.0
    velocity_std: float = 1.0 / 160.0
    measurement_std: float = 1.0 / 20.0


class KalmanFilter:
    """x_{k+1} = F x_k with F the constant-velocity model over one frame; z = H x."""

    def __init__(self, cfg: KalmanConfig | None = None) -> None:
        self.cfg = cfg or KalmanConfig()
        self._motion = np.eye(2 * NDIM)
        self._motion[:NDIM, NDIM:] = np.eye(NDIM)
        self._observe = np.eye(NDIM, 2 * NDIM)

    def _position_std(self, h_px: float, scale: float) -> np.ndarray:
        return np.array([scale * h_px, scale * h_px, ASPECT_POSITION_STD, scale * h_px])

    def initiate(self, measurement_xyah: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A new track's (mean (8,), covariance (8, 8)) from one xyah box, velocity zero."""
        z = np.asarray(measurement_xyah, dtype=float)
        mean = np.concatenate([z, np.zeros(NDIM)])
        h = z[3]
        std = np.concatenate(
            [
                2.0 * self._position_std(h, self.cfg.position_std),
                10.0
                * np.array(
                    [
                        self.cfg.velocity_std * h,
                        self.cfg.velocity_std * h,
                        ASPECT_VELOCITY_STD,
                        self.cfg.velocity_std * h,
                    ]
                ),
            ]
        )
        return mean, np.diag(std**2)

    def predict(self, mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mean, covariance) one frame later."""
        h = mean[3]
        q = np.concatenate(
            [
                self._position_std(h, self.cfg.position_std),
                [
                    self.cfg.velocity_std * h,
                    self.cfg.velocity_std * h,
                    ASPECT_VELOCITY_STD,
                    self.cfg.velocity_std * h,
                ],
            ]
        )
        f = self._motion
        return f @ mean, f @ covariance @ f.T + np.diag(q**2)

    def project(self, mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The predicted measurement: (xyah (4,), innovation covariance (4, 4))."""
        h = mean[3]
        r = np.array(
            [
                self.cfg.measurement_std * h,
                self.cfg.measurement_std * h,
                ASPECT_MEASUREMENT_STD,
                self.cfg.measurement_std * h,
            ]
        )
        hm = self._observe
        return hm @ mean, hm @ covariance @ hm.T + np.diag(r**2)

    def update(
        self, mean: np.ndarray, covariance: np.ndarray, measurement_xyah: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(mean, covariance) corrected by one xyah measurement."""
        z_pred, s = self.project(mean, covariance)
        pht = covariance @ self._observe.T
        # Solve S K^T = (P H^T)^T instead of inverting S: S is SPD and small.
        gain = np.linalg.solve(s, pht.T).T
        innovation = np.asarray(measurement_xyah, dtype=float) - z_pred
        new_mean = mean + gain @ innovation
        new_cov = covariance - gain @ s @ gain.T
        return new_mean, 0.5 * (new_cov + new_cov.T)  # keep it symmetric against round-off
