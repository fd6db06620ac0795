"""What makes a still face look alive (paper §5.3-§5.5): blinking, head motion, perturbation.

Each is a pure function of time and a seed, so every frame can be made in
any order and a run can be repeated exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imagetalk.types import TalkMask

__all__ = ["LifeSettings", "Life", "blink_times"]

_BLINK_CLOSE_S = 0.06  # lids close fast ...
_BLINK_OPEN_S = 0.10  # ... and open more slowly; a blink lasts 100-200 ms (paper §5.4)


@dataclass(frozen=True)
class LifeSettings:
    """Switches and strengths of the life-like motion.

    Attributes
    ----------
    blink : bool
        Semi-periodic eye blinks.
    head : float
        Head motion strength, 0 (still) to 2; 1 is a few pixels of small rotation.
    jitter_px : float
        Amplitude of the smooth perturbation of the control vertices (paper: 1-3 px).
    """

    blink: bool = True
    head: float = 1.0
    jitter_px: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.head <= 2.0:
            raise ValueError(f"head motion {self.head} is out of range; use 0 to 2")
        if not 0.0 <= self.jitter_px <= 5.0:
            raise ValueError(f"jitter {self.jitter_px} px is out of range; use 0 to 5")


def blink_times(duration_s: float, seed: int) -> np.ndarray:
    """Start times of blinks: every 2-6 s, sometimes a quick double blink.

    Examples
    --------
    >>> times = blink_times(60.0, seed=1)
    >>> bool(((np.diff(times) > 0.2) | (np.diff(times) < 0.5)).all())
    True
    """
    rng = np.random.default_rng([seed, 7])
    times: list[float] = []
    t = rng.uniform(0.8, 2.5)
    while t < duration_s + 6.0:
        times.append(t)
        if rng.random() < 0.15:
            times.append(t + 0.32)
            t += 0.32
        t += rng.uniform(2.0, 6.0)
    return np.array(times)


class Life:
    """Blinks, head motion and perturbation for one face over one utterance.

    Parameters
    ----------
    settings : LifeSettings
        What to animate and how strongly.
    mask : TalkMask
        The generic mask, for its vertex roles and groups.
    seed : int
        Random seed; the same seed gives the same motion.
    duration_s : float
        How long blinks are scheduled for.
    """

    def __init__(self, settings: LifeSettings, mask: TalkMask, seed: int, duration_s: float) -> None:
        self.settings = settings
        self._blinks = blink_times(duration_s, seed) if settings.blink else np.zeros(0)
        rng = np.random.default_rng([seed, 11])
        # Head motion: a few slow sinusoids per axis (yaw, pitch, roll), incommensurate periods.
        self._head_freq = rng.uniform(0.08, 0.45, size=(3, 3))
        self._head_phase = rng.uniform(0, 2 * math.pi, size=(3, 3))
        self._jitter_freq = rng.uniform(0.3, 1.2, size=(2, 3))
        self._jitter_phase = rng.uniform(0, 2 * math.pi, size=(2, 3))
        self._jitter_wave = rng.uniform(1.0, 3.0, size=(2, 3, 2))
        self._moving = mask.roles == "face"
        nose = [i for i, lm in enumerate(mask.landmark_ids) if lm in (1, 4)]
        self._nose = nose
        oval = list(mask.groups.get("face_oval", ()))
        self._oval = oval

    def blink_weight(self, time_s: float) -> float:
        """How closed the eyes are at ``time_s``, 0 (open) to 1 (closed)."""
        if not len(self._blinks):
            return 0.0
        index = int(np.searchsorted(self._blinks, time_s, side="right")) - 1
        if index < 0:
            return 0.0
        since = time_s - self._blinks[index]
        if since < _BLINK_CLOSE_S:
            return since / _BLINK_CLOSE_S
        if since < _BLINK_CLOSE_S + _BLINK_OPEN_S:
            return 1.0 - (since - _BLINK_CLOSE_S) / _BLINK_OPEN_S
        return 0.0

    def expressions(self, time_s: float) -> dict[str, float]:
        """Expressions to blend in at ``time_s`` (the blink)."""
        weight = self.blink_weight(time_s)
        return {"blink": weight} if weight > 0 else {}

    def _head(self, time_s: float) -> np.ndarray:
        waves = np.sin(2 * math.pi * self._head_freq * time_s + self._head_phase)
        return waves.mean(axis=1)  # yaw, pitch, roll in [-1, 1]

    def move(self, time_s: float, vertices: np.ndarray) -> np.ndarray:
        """Apply head motion and perturbation to posed vertices (pixels); the guard ring stays."""
        strength, jitter = self.settings.head, self.settings.jitter_px
        if strength == 0 and jitter == 0:
            return vertices
        moved = vertices.copy()
        face = vertices[self._moving]
        centre = face[self._oval].mean(axis=0) if self._oval else face.mean(axis=0)
        radius = float(np.ptp(face[:, 0])) / 2 or 1.0
        if strength:
            yaw, pitch, roll = self._head(time_s) * strength
            # The paper's linear transform (§5.3): vertices shift in one direction, the
            # centre of the face (nearer the viewer) more than its rim, suggesting a turn.
            distance = np.linalg.norm(face - centre, axis=1) / radius
            depth = np.clip(1.0 - 0.45 * distance**2, 0.35, 1.0)[:, None]
            shift = np.array([yaw * 0.035, pitch * 0.025]) * radius
            angle = roll * 0.025
            rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
            face = centre + (face - centre) @ rotation.T + shift * depth
        if jitter:
            # Smooth in space as well as time, so neighbouring vertices move together
            # and thin triangles (closed lips, a blinking lid) never cross over.
            relative = (face - centre) / radius
            for axis in range(2):
                phase = (self._jitter_phase[axis][None, :] + 2 * math.pi * self._jitter_freq[axis] * time_s
                         + relative @ self._jitter_wave[axis].T)
                face[:, axis] += jitter * np.sin(phase).mean(axis=1)
        moved[self._moving] = face
        return moved
