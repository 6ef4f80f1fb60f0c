"""The simulated station under supervision: commanded bases → the perturbed physics →
frames of the synthetic camera, on the camera's clock.

The supervisor only commands bases and reads frames; the plant keeps the truth. Every frame
re-simulates the whole run commanded so far with the same perturbation and seed: the
simulator is causal (a prefix of commands gives the prefix of the states, and the stage
noise of `Perturbation.apply_bases` is drawn in sample order), so the state a frame shows
is the state of the final run at that instant.
"""

from __future__ import annotations

import bisect
import threading
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.closedloop.observe import Observation
from microdex.errors import InputError
from microdex.mechanics.fibre import FibreLaw
from microdex.model import FINGER_COUNT, Pose, Scene, StageLimits
from microdex.sim import Perturbation, Trace, simulate_bases
from microdex.sim.simulate import GrowingRun
from microdex.vision import render, view_of_scene
from microdex.vision.camera_clock import scene_camera
from microdex.vision.estimate import StageCameraMap

Array = NDArray[np.float64]
MODEL_SIGMA = (0.1e-6, 1e-3, 0.05e-6)  # pose x, y (m), θ (rad, 0.057°), tip (m)
OPERATOR_STOP = "stopped by operator"


class Plant(Protocol):
    """What the supervisor drives: stages that play base samples, and a camera."""

    @property
    def scene(self) -> Scene: ...

    @property
    def calibration(self) -> StageCameraMap: ...

    @property
    def limits(self) -> StageLimits: ...

    def now(self) -> float: ...

    def position(self) -> Array: ...

    def move(self, t: Array, base: Array) -> None: ...

    def commanded(self) -> tuple[Array, Array]: ...

    def frame(self) -> tuple[NDArray[np.generic], Array, float]: ...


def frame_seed(seed: int) -> int:
    """The camera's noise seed for a run whose stage errors are drawn from `seed`: another
    stream, so that the frames' noise does not repeat the stages' draws."""
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0])


def identity_calibration(scene: Scene) -> Calibration:
    """Stages aligned with W (H_i = C, eq. (18)): the simulated station's bases are commanded
    in W directly; what calibration gets wrong is the perturbation's `base_offset`."""
    cam = scene_camera(scene)[1]
    return Calibration(cam, tuple(FingerCalibration(cam.work_to_image_matrix, 0.0)
                                  for _ in range(FINGER_COUNT)))


class Commands:
    """The bases commanded so far, sample by sample: a plant's bookkeeping."""

    def __init__(self) -> None:
        self._t: list[float] = []
        self._base: list[Array] = []

    def now(self) -> float:
        """The time of the last commanded sample (s)."""
        return self._t[-1] if self._t else 0.0

    def position(self) -> Array:
        """The last commanded bases (3, 2) in W."""
        if not self._base:
            raise InputError("plant", "no samples", "has not been moved yet")
        return self._base[-1].copy()

    def commanded(self, since: int = 0) -> tuple[Array, Array]:
        """Everything commanded so far (from sample `since` on): t (N,), base (N, 3, 2)."""
        return np.asarray(self._t[since:]), np.asarray(self._base[since:])

    def _following(self, t: Array, base: Array) -> tuple[Array, Array]:
        """Samples t (n,) of bases (n, 3, 2) as arrays, checked to follow the last one."""
        ta = np.asarray(t, dtype=float).reshape(-1)
        ba = np.asarray(base, dtype=float).reshape(len(ta), FINGER_COUNT, 2)
        if self._t and len(ta) and not ta[0] > self._t[-1]:
            raise InputError("plant.move t", float(ta[0]),
                             f"must follow the last sample at {self._t[-1]:.6g} s")
        return ta, ba

    def _append(self, t: Array, base: Array) -> None:
        self._t.extend(t.tolist())
        self._base.extend(base)


class Stoppable:
    """A plant that an operator may stop from any thread: the request is honoured at its
    next move or frame (`stop_requested`), with `stop_reason`. It keeps the last image."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.stop_reason: str | None = None
        self.image: NDArray[np.generic] | None = None
        self._stop = threading.Event()

    def request_stop(self, reason: str = OPERATOR_STOP) -> None:
        """Stop at the next move or frame (from any thread): the stages stay at rest."""
        if not self._stop.is_set():
            self.stop_reason = reason
            self._stop.set()

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()


class SimPlant(Commands):
    """The quasi-static simulator as a station: `perturb` and `seed` are the true physics
    and stage errors (unknown to the supervisor), `frame_seed` the camera's noise."""

    def __init__(self, scene: Scene, perturb: Perturbation | None = None, seed: int = 0,
                 frame_seed: int = 0) -> None:
        super().__init__()
        self.scene = scene
        self.perturb = perturb or Perturbation()
        self.seed = seed
        self.limits = scene.stages
        self.clock, self.camera, self.optics = scene_camera(scene)
        self.calibration = identity_calibration(scene)
        self._rng = np.random.default_rng(frame_seed)
        self._truth = GrowingRun(scene, perturb=self.perturb, seed=seed)
        self._simulated = 0  # commanded samples simulated so far
        self.frames = 0

    def move(self, t: Array, base: Array) -> None:
        """Play samples t (n,) of bases (n, 3, 2), after the last one."""
        self._append(*self._following(t, base))

    def simulate(self, **options: Any) -> Trace:
        """The true run of everything commanded so far (`simulate_bases` options)."""
        t, base = self.commanded()
        return simulate_bases(t, base, self.scene, perturb=self.perturb, seed=self.seed,
                              **options)

    def _exposed(self) -> tuple[Pose, Array, Array, float]:
        """Wait (holding still) for the first frame exposed after the stages came to rest:
        the true pose, tips (3, 2) and bases (3, 2) at its exposure, and its time. The true
        run grows with the commands (`GrowingRun`: the states `simulate` goes through)."""
        rest = self.now()
        delivery = self.clock.next_delivery(rest + self.clock.latency)
        exposure = delivery - self.clock.latency
        if delivery > rest:
            self.move(np.array([delivery]), self.position()[None])
        t, base = self.commanded(since=self._simulated)
        if len(t):
            self._truth.extend(t, base)
            self._simulated += len(t)
        truth = self._truth.record
        self.frames += 1
        pose, tip, base = truth.sample(bisect.bisect_right(truth.t, exposure) - 1)
        return Pose(*map(float, pose)), tip, base, exposure

    def frame(self) -> tuple[NDArray[np.generic], Array, float]:
        """That frame, rendered by the synthetic camera: the image, the stage positions at
        its exposure (W) and the exposure time."""
        pose, tip, base, exposure = self._exposed()
        view = view_of_scene(self.scene, pose, tip, base, supports=True)
        return render(view, self.camera, self.optics, self._rng), self.position(), exposure

    def measure(self, law: FibreLaw, tare: Array) -> Observation:
        """That frame's measurement by the measurement model: the true pose and tips with
        Gaussian errors of `MODEL_SIGMA` (m, m, rad, m), no image. Campaigns use it for speed
        (a rendered frame and its estimate take 0.1-0.3 s); the camera's own errors on the
        simulator's states are 0.046 µm, 0.036° and 0.017 µm (tests/test_vision_track.py,
        which bounds them at 0.5 µm and 0.1°)."""
        true, tip, _, exposure = self._exposed()
        s_xy, s_th, s_tip = MODEL_SIGMA
        pose = Pose(true.x + float(self._rng.normal(0, s_xy)),
                    true.y + float(self._rng.normal(0, s_xy)),
                    true.theta + float(self._rng.normal(0, s_th)))
        tips = tip + self._rng.normal(0, s_tip, size=(FINGER_COUNT, 2))
        base = self.position() + tare
        forces = np.array([law.spring(*(base[i] - tips[i]))[:2] for i in range(FINGER_COUNT)])
        sigma = np.full(FINGER_COUNT, law.k * s_tip)
        return Observation(exposure, pose, "", base, tips, forces, sigma, ("",) * FINGER_COUNT)
