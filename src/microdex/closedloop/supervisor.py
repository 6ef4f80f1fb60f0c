"""The closed-loop supervisor (issue 13): plays a plan on a station and corrects it from the
camera.

1. Tare: at the end of the approach every fibre is free, so the offset of its tip from its
   base (calibration error plus fibre tilt) is measured and subtracted from every later
   command, and added to the base in every force f(B − F) (eq. (1)).
2. Grasp: the pick-up fingers (the pair the press plan uses at the scene's adhesion)
   squeeze to the least grasp force the checks allow at the probe's adhesion
   (`replan.PROBE_ADHESION`), each finger moved along its contact normal until its
   estimated normal force is within `force_tolerance` of it (a finger already there is
   held while the other moves).
3. Friction probe: the tips slide down the faces (their friction pressing the object onto
   the substrate) until seen to slip, at 0.9 and 0.45 of the grasp's squeeze:
   T = μ (N + A_fo) at each slip (eq. (2) with the pull-off), so μ = ΔT/ΔN.
   Lift: the bases rise in steps; before each step the squeeze is raised only as far as
   the next step needs at the finger that pulls most, |T| + k δ ≤ `cone_share` of the
   measured cone (one squeeze for both, since unequal ones slide the object), never
   beyond the fibre's strength (13a), until the image shows the object off the substrate.
   The adhesion it took is then known, and the rest is re-planned for it and the μ.
4. After each rotation, translation and regrasp the pose error is measured. After a
   rotation, and before the place, an error beyond the policy's thresholds re-plans the
   rest from the measured held state (planning.plan_from_held: its checks (5)-(7)
   included) and the run goes on with the new plan. Elsewhere, below those thresholds, or
   where that re-plan fails, the holding fingers correct it (a shift for position, a
   further roll along the plan's own rotation for the angle), within the friction margin
   of (5)-(7).
5. Every measurement and correction is logged; the run stops, all axes still, with a
   one-line reason when a correction would exceed a limit, the object or a fibre is lost
   from view, or the object detaches unexpectedly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.closedloop.friction import (
    Cone,
    Slip,
    combined_slope,
    drift_sigma,
    friction_slope,
)
from microdex.closedloop.moves import straight_move
from microdex.closedloop.observe import Observation, observe
from microdex.closedloop.plant import Plant, SimPlant
from microdex.closedloop.recover import RecoveryPolicy, ReleaseRecovery
from microdex.closedloop.replan import (
    PROBE_ADHESION,
    held_state,
    holding_fingers,
    measured_friction,
    pickup_fingers,
    plan_for_adhesion,
)
from microdex.errors import MicrodexError, PlanningError
from microdex.mechanics.fibre import FibreLaw, scene_fibre_law
from microdex.model import FINGER_COUNT
from microdex.planning import Plan, gripped_at_rotation_force, plan_from_held
from microdex.sim import Perturbation
from microdex.sim.outcome import POSITION_TOL
from microdex.vision.track import max_bending

Array = NDArray[np.float64]
LIFT = np.array([0.0, 1.0])  # lifting moves the object in +y, off the substrate (DESIGN §1)
NOISE_LENGTH = Perturbation.noise_length  # m: the stages' error decorrelates over this travel
CHECKPOINTS = ("rotate", "translate", "regrasp")  # phases after which the pose is corrected
PLACING = ("place", "release")  # a checkpoint before these re-plans, as one after a rotation


Observer = Callable[[Any, FibreLaw, Array, float], Observation]
"""How the supervisor measures: (plant, fibre law, tare, expected angle) -> Observation."""


def camera_observer(plant: Plant, law: FibreLaw, tare: Array, theta: float) -> Observation:
    """A frame of the plant's camera through the vision estimator (`observe`)."""
    image, stage, exposure = plant.frame()
    return observe(image, stage, exposure, plant.calibration, plant.scene, law, tare, theta)


def model_observer(plant: SimPlant, law: FibreLaw, tare: Array, theta: float) -> Observation:
    """The simulated plant's measurement model (`SimPlant.measure`): no image."""
    return plant.measure(law, tare)


@dataclass(frozen=True)
class Policy:
    """The supervisor's tolerances and limits (SI)."""

    force_tolerance: float = 0.05  # relative error of a squeeze left uncorrected
    grasp_iterations: int = 4
    lift_step: float = 0.5e-6  # m the bases rise between two frames while the object sticks
    max_lift: float = 40e-6  # m of rise without detachment before giving up
    cone_share: float = 0.95  # of μ the tangential/normal ratio may reach at the next step
    detach_rise: float = 0.5e-6  # m above its resting height: the object has left
    position_tolerance: float = 0.3e-6  # m of pose error left uncorrected
    angle_tolerance: float = math.radians(0.03)
    max_shift: float = 10e-6  # m: a larger pose error is a lost object, not a correction
    max_turn: float = math.radians(2.0)
    let_go_share: float = 0.25  # of the planned force: below it a holding fibre let go
    max_drift: float = POSITION_TOL  # m the released object may move (the task's tolerance)
    friction_start: float = 0.2  # the friction probe's first travel down, in N/k
    friction_high: float = 0.9  # the probe's first squeeze, a share of the grasp's
    friction_end: float = 0.48  # T/N at which it stops if no tip slid: hypot(0.9, 0.43) < 1
    friction_low: float = 0.5  # the probe's second squeeze, a share of its first
    friction_sigmas: float = 3.0  # the probe's T and μ are used less this many σ
    # a carried-away released object is put back and pressed off (recover.py); None stops
    recovery: RecoveryPolicy | None = field(default_factory=RecoveryPolicy)
    # a larger error re-plans from the held state (about 6 and 5 σ of the measurement
    # model's 0.1 µm and 0.057°); a smaller one is left to the correction: at 3 σ (0.3 µm,
    # 0.15°) 150 draws of the paper's uncertainty re-planned 352 times for one success less
    replan_shift: float = 0.6e-6  # m
    replan_angle: float = math.radians(0.3)
    max_replans: int = 4  # re-plans from a held state in a run; then the shift/roll correction
    replan_support_gap: float = 2e-6  # m: a held re-plan's supports this close is refused
    # (the stages' error and the held offsets are about 1 µm: a 0.38 µm gap collided)


class GaveUp(MicrodexError):
    """The supervisor stopped the run; the message is the one-line reason."""


@dataclass(frozen=True)
class SupervisedRun:
    """What the supervisor commanded: t (N,), base (N, 3, 2) in W, the phases it played,
    its log (one JSON-ready dict per measurement or correction), the reason it stopped
    early (None when it finished), the plan it followed after re-planning for the adhesion,
    and the plans it re-planned from held states after that, in order."""

    t: Array
    base: Array
    phases: tuple[dict[str, Any], ...]
    log: tuple[dict[str, Any], ...]
    stopped: str | None
    plan: Plan
    held_plans: tuple[Plan, ...] = ()


def _face_axes(force: Array) -> tuple[Array, Array]:
    """The unit normal of a contact (along its planned force on the object) and the face's
    tangent that points down (towards the substrate)."""
    n = force / np.linalg.norm(force)
    t = np.array([-n[1], n[0]])
    return n, (t if float(t @ LIFT) <= 0.0 else -t)


def _phase_ranges(p: Plan, name: str) -> list[tuple[int, int]]:
    """Sample indices [start, end] of each of the plan's phases called `name`."""
    t = p.samples.t
    return [(int(np.searchsorted(t, ph.t_start - 1e-12)),
             int(np.searchsorted(t, ph.t_end - 1e-12))) for ph in p.phases if ph.name == name]


def _phase_range(p: Plan, name: str) -> tuple[int, int]:
    """Sample indices [start, end] of the plan's first phase `name`."""
    found = _phase_ranges(p, name)
    if not found:
        raise GaveUp(f"closed loop: the plan has no {name} phase")
    return found[0]


class Supervisor:
    """Runs `plan` on `plant` in closed loop (see the module's steps)."""

    def __init__(self, plan: Plan, plant: Plant, policy: Policy | None = None,
                 observer: Observer | None = None,
                 on_log: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.plan = plan
        self.plant = plant
        self.observer = observer or camera_observer
        self.on_log = on_log
        self.policy = policy or Policy()
        # its own squeeze and lift (steps 2-4) take the place of a blended one, whose rise
        # runs into the first stroke: the plans it follows are made without the blend
        self.scene = replace(plan.scene, task=replace(plan.scene.task,
                                                      blend_lift_and_place=False))
        self.law = scene_fibre_law(self.scene)
        self.mu = self.scene.contact.friction
        self.tare = np.zeros((FINGER_COUNT, 2))
        self._tare_index = 0
        self.log: list[dict[str, Any]] = []
        self.phases: list[dict[str, Any]] = []
        self.force_limit = self.law.k * max_bending(self.scene.finger)  # (13a)
        self.borne = 0.0  # N: the largest force a fibre was seen to bear so far
        self.held_plans: list[Plan] = []

    # -- the plant ---------------------------------------------------------------------------

    def _note(self, kind: str, **values: Any) -> None:
        self._record({"kind": kind, "t": round(self.plant.now(), 6), **values})

    def _record(self, record: dict[str, Any]) -> None:
        """Keep a log record and hand it on at once (a run log written as it goes)."""
        self.log.append(record)
        if self.on_log is not None:
            self.on_log(record)

    def _look(self, expected_theta: float) -> Observation:
        obs = self.observer(self.plant, self.law, self.tare, expected_theta)
        self._record({"kind": "measure", **obs.to_log()})
        seen = np.hypot(*obs.forces.T)
        self.borne = max(self.borne, float(np.max(seen, initial=0.0, where=np.isfinite(seen))))
        if obs.pose is None:
            raise GaveUp(f"object lost from view at t = {obs.t:.3f} s: {obs.object_reason}")
        return obs

    def _go(self, target: Array, phase: str, fingers: tuple[int, ...] = ()) -> None:
        """A straight move of the commanded bases to `target` (3, 2), as phase `phase` with
        `fingers` (from 0) holding."""
        t0 = self.plant.now()
        t, base = straight_move(self.plant.position(), target, t0, self.plant.limits)
        self.plant.move(t, base)
        self._phase(phase, t0, tuple(f + 1 for f in fingers))

    def _play(self, p: Plan, a: int, b: int, schedule: Array) -> None:
        """Play samples a+1..b of plan `p`, from where the plant is (sample a), with the tare
        and the corrections `schedule` (len(p) , 3, 2) applied."""
        if b <= a:
            return
        shift = self.plant.now() - float(p.samples.t[a])
        t = p.samples.t[a + 1:b + 1] + shift
        self.plant.move(t, p.samples.base[a + 1:b + 1] - self.tare + schedule[a + 1:b + 1])

    def _phase(self, name: str, t0: float, fingers: tuple[int, ...]) -> None:
        self.phases.append({"name": name, "t_start": t0, "t_end": self.plant.now(),
                            "fingers": list(fingers)})

    # -- the steps ---------------------------------------------------------------------------

    def _tare(self, probe: Plan) -> None:
        a, b = _phase_range(probe, "approach")
        t0 = self.plant.now()
        self.plant.move(probe.samples.t[a:b + 1] - probe.samples.t[a] + t0 + 1e-3,
                        probe.samples.base[a:b + 1])
        self._phase("approach", t0, ())
        obs = self._look(float(probe.samples.object_pose[b, 2]))
        for i, why in enumerate(obs.lost):
            if why:
                raise GaveUp(f"finger {i + 1} lost from view at the tare: {why}")
        self.tare = obs.tips - obs.base  # the free fibre's tip offset (f = 0)
        self._tare_index = len(self.plant.commanded()[0]) - 1
        self._note("tare", offset_um=np.round(self.tare * 1e6, 4).tolist())

    def _squeeze_to(self, p: Plan, j: int, fingers: tuple[int, ...], obs: Observation
                    ) -> Observation:
        """Move each finger along its contact normal until its normal force is the plan's
        at sample j (`grasp_iterations` frames at most)."""
        normal = {i: p.samples.force[j, i] / np.linalg.norm(p.samples.force[j, i])
                  for i in fingers}
        target = {i: float(np.linalg.norm(p.samples.force[j, i])) for i in fingers}
        theta = float(p.samples.object_pose[j, 2])
        for _ in range(self.policy.grasp_iterations):
            step = np.zeros((FINGER_COUNT, 2))
            for i in fingers:
                self._check_tracked(obs, i)
                err = target[i] - float(obs.forces[i] @ normal[i])
                if abs(err) > self.policy.force_tolerance * target[i]:
                    step[i] = normal[i] * err / self.law.k
            if not step.any():
                break
            self._note("squeeze", move_um=np.round(step * 1e6, 4).tolist())
            self._go(self.plant.position() + step, "squeeze", fingers)
            obs = self._look(theta)
        return obs

    def _check_tracked(self, obs: Observation, i: int) -> None:
        if obs.lost[i]:
            raise GaveUp(f"finger {i + 1} lost from view at t = {obs.t:.3f} s: {obs.lost[i]}")

    def _friction_probe(self, probe: Plan, j: int, fingers: tuple[int, ...],
                        obs: Observation) -> tuple[Observation, dict[int, Cone]]:
        """Measure the pick-up contacts' friction cones before the lift, T = μ (N + A_fo)
        at the slip (eq. (2) with the finger's pull-off): a slip at N_1 = `friction_high`
        times the grasp's squeeze (at T/N ≤ `friction_end` the fibre then bends no more
        than at the grasp), one at `friction_low` N_1 (`_slip`), the grasp's squeeze
        restored. μ is the slope between the two (the pull-off cancels), less
        `friction_sigmas` σ, at least the scene's μ; each cone holds its first slip's T_1,
        less that bound, at N_1. Returns the last frame and the cones."""
        pol = self.policy
        k = self.law.k
        theta = float(probe.samples.object_pose[j, 2])
        axes = {i: _face_axes(probe.samples.force[j, i]) for i in fingers}
        grasp = {i: float(obs.forces[i] @ axes[i][0]) for i in fingers}
        move = np.zeros((FINGER_COUNT, 2))
        for i in fingers:
            move[i] = -axes[i][0] * (1 - pol.friction_high) * grasp[i] / k
        self._go(self.plant.position() + move, "friction_probe", fingers)
        obs, high = self._slip(self._look(theta), axes, theta)
        for i in fingers:
            squeeze = float(obs.forces[i] @ axes[i][0])
            move[i] = -axes[i][0] * (1 - pol.friction_low) * squeeze / k
        self._go(self.plant.position() + move, "friction_probe", fingers)
        obs, low = self._slip(self._look(theta), axes, theta)
        slopes = [s for i in fingers if (s := friction_slope(high[i], low[i])) is not None]
        found = combined_slope(slopes)
        mu = self.mu if found is None else max(found[0] - pol.friction_sigmas * found[1],
                                               self.mu)
        for i in fingers:  # back to the grasp's squeeze
            move[i] = axes[i][0] * (grasp[i] - float(obs.forces[i] @ axes[i][0])) / k
        self._go(self.plant.position() + move, "friction_probe", fingers)
        cones = {i: Cone(high[i].normal, high[i].tangential
                         - pol.friction_sigmas * high[i].sigma, mu) for i in fingers}
        self._note("friction", mu=None if found is None else round(found[0], 5),
                   mu_sigma=None if found is None else round(found[1], 5), used=round(mu, 5),
                   **{f"finger{i + 1}": [{"normal_uN": round(s.normal * 1e6, 3),
                                          "tangential_uN": round(s.tangential * 1e6, 3),
                                          "sigma_uN": round(s.sigma * 1e6, 3), "slid": s.slid}
                                         for s in (high[i], low[i])] for i in fingers})
        self.mu = mu
        return self._look(theta), cones

    def _slip(self, obs: Observation, axes: dict[int, tuple[Array, Array]], theta: float
              ) -> tuple[Observation, dict[int, Slip]]:
        """Slide the fingers' tips down their faces until they slip: the bases go down,
        first by `friction_start` N/k, then by `lift_step` a frame, the tips' friction
        pressing the object onto the substrate (it stays put: no failure). A tip seen to
        slide down the face (by more than half a step) is on its cone; its finger stops
        there, or once T/N reaches `friction_end` (a lower bound); a finger that does neither
        in `max_lift` of travel stops the run. The bases then go back
        up by the tangential deflection seen (T = 0 again). Returns the last frame and
        each finger's slip."""
        pol = self.policy
        k = self.law.k
        down = np.zeros((FINGER_COUNT, 2))
        for i in axes:
            self._check_tracked(obs, i)
            down[i] = -LIFT * pol.friction_start * float(obs.forces[i] @ axes[i][0]) / k
        start = len(self.plant.commanded()[0]) - 1
        slips: dict[int, Slip] = {}
        travel = dict.fromkeys(axes, 0.0)  # m down, by frames
        before = obs
        while len(slips) < len(axes):
            self._go(self.plant.position() + down, "friction_probe", tuple(axes))
            seen = self._look(theta)
            down = np.zeros((FINGER_COUNT, 2))
            for i, (n_i, t_i) in axes.items():
                if i in slips:
                    continue
                self._check_tracked(seen, i)
                n, t = float(seen.forces[i] @ n_i), float(seen.forces[i] @ t_i)
                if n <= 0.0:
                    raise GaveUp(f"finger {i + 1} lost its squeeze in the friction probe: "
                                 f"N = {n * 1e6:.3g} µN")
                slid = float((seen.tips[i] - before.tips[i]) @ t_i) > pol.lift_step / 2
                if slid or t >= pol.friction_end * n:
                    sigma = partial(self._friction_sigma, seen, i, n_i, t_i, t / n)
                    slips[i] = Slip(n, t, slid, sigma(self._tare_index), sigma(start))
                elif travel[i] >= pol.max_lift:
                    raise GaveUp(f"finger {i + 1} neither slipped nor loaded its cone in "
                                 f"{travel[i] * 1e6:.3g} µm of the friction probe")
                else:
                    down[i] = -LIFT * pol.lift_step
                    travel[i] += pol.lift_step
            before = seen
        back = np.zeros((FINGER_COUNT, 2))
        for i, (_, t_i) in axes.items():  # undo the tangential deflection: T = 0
            back[i] = -t_i * max(float(before.forces[i] @ t_i), 0.0) / k
        self._go(self.plant.position() + back, "friction_probe", tuple(axes))
        return self._look(theta), slips

    def _friction_sigma(self, obs: Observation, i: int, n_i: Array, t_i: Array,
                        mu: float, start: int) -> float:
        """σ of finger i's T − μ N in a slip (N), against the forces read at sample
        `start`: the force's measured σ and the change of the stages' error over the path
        since then (`drift_sigma`, with the scene's stage σ)."""
        _, base = self.plant.commanded()
        path = np.abs(np.diff(base[start:, i], axis=0)).sum(axis=0)  # x, y
        drift = drift_sigma(path, self.scene.stages.sigma, NOISE_LENGTH)
        along = t_i - mu * n_i  # T − μ N as a linear form on the base's error
        stage = self.law.k * float(np.hypot(*(along * drift)))
        return math.hypot(float(obs.force_sigma[i]) * math.hypot(1.0, mu), stage)

    def _lift(self, probe: Plan, j: int, fingers: tuple[int, ...], obs: Observation,
              cones: dict[int, Cone] | None = None) -> tuple[Observation, float]:
        """Raise the bases until the object leaves the substrate; the adhesion (Pa) it took."""
        pol = self.policy
        normal = {i: probe.samples.force[j, i] / np.linalg.norm(probe.samples.force[j, i])
                  for i in fingers}
        assert obs.pose is not None  # `_look` stops the run on a frame without the object
        rest_y = obs.pose.y
        theta = float(probe.samples.object_pose[j, 2])
        k, delta = self.law.k, pol.lift_step
        cones = cones or {i: Cone(0.0, 0.0, self.mu) for i in fingers}  # the cone μ N
        risen = 0.0
        pulled = 0.0
        while True:
            for i in fingers:
                self._check_tracked(obs, i)
            tangential = {i: float(np.linalg.norm(obs.forces[i] - (obs.forces[i] @ normal[i])
                                                  * normal[i])) for i in fingers}
            # one squeeze for both: unequal ones push the object sideways on a substrate
            # that, near detachment, holds almost nothing
            needs = {i: cones[i].squeeze_for((tangential[i] + k * delta) / pol.cone_share)
                     for i in fingers}
            worst = max(fingers, key=lambda i: needs[i])
            need = needs[worst]
            if math.hypot(need, tangential[worst] + k * delta) > self.force_limit:
                raise GaveUp(f"finger {worst + 1}: the squeeze the lift needs, "
                             f"{need * 1e6:.4g} µN, exceeds the fibre's strength, "
                             f"{self.force_limit * 1e6:.4g} µN (13a)")
            step = np.zeros((FINGER_COUNT, 2))
            for i in fingers:
                squeeze = float(obs.forces[i] @ normal[i])
                step[i] = normal[i] * max(need - squeeze, 0.0) / k + LIFT * delta
            pulled = sum(abs(float(obs.forces[i] @ LIFT)) for i in fingers)
            self._note("lift_step", move_um=np.round(step * 1e6, 4).tolist())
            self._go(self.plant.position() + step, "lift", fingers)
            risen += delta
            obs = self._look(theta)
            assert obs.pose is not None
            if obs.pose.y - rest_y > pol.detach_rise:
                # confirmed by the next frame, the stages still: a single frame's pose
                # error (σ 0.1 µm in y with the measurement model) passes 0.5 µm about
                # once in 6000 frames, and a false detachment re-plans for an adhesion the
                # object never left
                obs = self._look(theta)
                assert obs.pose is not None
                if obs.pose.y - rest_y > pol.detach_rise:
                    break
            if risen > pol.max_lift:
                raise GaveUp(f"no detachment after {risen * 1e6:.3g} µm of lift (limit "
                             f"{pol.max_lift * 1e6:.3g} µm)")
        body = self.scene.body
        area = body.face_area(body.resting_edge(self.scene.initial_angle))  # S of (14)
        # the pull before the last step, plus what that step added
        adhesion = (pulled + len(fingers) * k * delta) / area
        assert obs.pose is not None
        self._note("detached", rise_um=round((obs.pose.y - rest_y) * 1e6, 4),
                   adhesion_kPa=round(adhesion / 1e3, 4))
        return obs, adhesion

    def _error(self, p: Plan, j: int, obs: Observation) -> tuple[Array, float]:
        assert obs.pose is not None
        want = p.samples.object_pose[j]
        return (np.array([obs.pose.x, obs.pose.y]) - want[:2],
                float(obs.pose.theta - want[2]))

    def _roll_rate(self, p: Plan, j: int, pair: tuple[int, ...]) -> Array | None:
        """dB/dθ (3, 2) of the plan's `rotate` phase by `pair` that ends or starts at sample
        j, over its samples nearest j that turn the object by at least 1°; None if there is
        no such phase."""
        th = p.samples.object_pose[:, 2]
        for start, end in _phase_ranges(p, "rotate"):
            if j not in (start, end) or holding_fingers(p, start + 1) != pair:
                continue
            a, b = (j, j + 1) if j == start else (j - 1, j)
            while abs(th[b] - th[a]) < math.radians(1.0) and (b < end if j == start
                                                              else a > start):
                a, b = (a, b + 1) if j == start else (a - 1, b)
            if abs(th[b] - th[a]) < math.radians(1.0):
                continue
            rate = np.zeros((FINGER_COUNT, 2))
            for i in pair:
                rate[i] = (p.samples.base[b, i] - p.samples.base[a, i]) / (th[b] - th[a])
            return rate
        return None

    def _check_cone(self, obs: Observation, pair: tuple[int, ...], p: Plan, j: int,
                    turn: float) -> None:
        """From (6): the contacts' offset along the faces after a further roll by `turn`,
        conservatively |Δy_c| + 2 R_d |turn| ≤ μ L (either sign of the roll's drift), with
        L the grip width."""
        if len(pair) != 2:
            return
        a, b = pair
        n = p.samples.force[j, a] / np.linalg.norm(p.samples.force[j, a])
        d = obs.tips[b] - obs.tips[a]
        width = abs(float(d @ n)) - 2 * self.scene.finger.radius
        offset = abs(float(d @ np.array([-n[1], n[0]])))
        need = offset + 2 * self.scene.finger.radius * abs(turn)
        if need > self.mu * width:
            raise GaveUp(f"a correction of {math.degrees(turn):.3g}° is beyond the friction "
                         f"cone (6): contact offset {need * 1e6:.3g} µm exceeds μ L = "
                         f"{self.mu * width * 1e6:.3g} µm")

    def _correct(self, p: Plan, j: int, obs: Observation, schedule: Array) -> Observation:
        """Measure the pose error at sample j of `p` and correct it with the holding fingers.
        Each correction stays in `schedule` for the rest of the run: a finger that lets go
        later lands off by it (below a micrometre), where fading it out over the free
        stretch would add speed to moves the plan already runs at the stages' limit."""
        pol = self.policy
        held = holding_fingers(p, j)
        shift, turn = self._check_hold(p, j, obs)
        if len(held) < 2:
            return obs
        move = np.zeros((FINGER_COUNT, 2))
        if abs(turn) > pol.angle_tolerance:
            rate = self._roll_rate(p, j, held)
            if rate is not None:
                self._check_cone(obs, held, p, j, turn)
                move -= rate * turn
        if float(np.linalg.norm(shift)) > pol.position_tolerance:
            for i in held:
                move[i] -= shift
        if not move.any():
            return obs
        self._note("correct", error_um=np.round(shift * 1e6, 4).tolist(),
                   error_deg=round(math.degrees(turn), 5),
                   move_um=np.round(move * 1e6, 4).tolist())
        self._go(self.plant.position() + move, "correct", held)
        schedule[j + 1:, list(held)] += move[list(held)]
        return self._look(float(p.samples.object_pose[j, 2]))

    def _check_hold(self, p: Plan, j: int, obs: Observation) -> tuple[Array, float]:
        """The pose error (shift, turn) at sample j of `p`; a stop when a holding fibre let
        go or the error is beyond the policy's limits (a detached object)."""
        pol = self.policy
        for i in holding_fingers(p, j):
            self._check_tracked(obs, i)
            planned = float(np.linalg.norm(p.samples.force[j, i]))
            if float(np.linalg.norm(obs.forces[i])) < pol.let_go_share * planned:
                raise GaveUp(f"finger {i + 1} let go of the object unexpectedly at t = "
                             f"{obs.t:.3f} s: {np.linalg.norm(obs.forces[i]) * 1e6:.3g} µN "
                             f"against {planned * 1e6:.3g} µN planned")
        shift, turn = self._error(p, j, obs)
        if float(np.linalg.norm(shift)) > pol.max_shift or abs(turn) > pol.max_turn:
            raise GaveUp(f"the object is {np.linalg.norm(shift) * 1e6:.3g} µm and "
                         f"{math.degrees(turn):.3g}° from its planned pose at t = {obs.t:.3f} s"
                         f" (limits {pol.max_shift * 1e6:.3g} µm, "
                         f"{math.degrees(pol.max_turn):.3g}°): it detached unexpectedly")
        return shift, turn

    def _replan_held(self, p: Plan, j: int, obs: Observation, after: str
                     ) -> tuple[Plan, Array] | None:
        """The rest of `p` re-planned from the held state measured at its sample j (after
        phase `after`) when the pose error there is beyond `replan_shift` or
        `replan_angle`, and its
        corrections schedule; None when it is not, or when no re-plan passes (logged: the
        correction then takes over).

        The re-plan starts from the grip at F_r at the measured pose and contacts
        (`gripped_at_rotation_force`), and the holding bases keep their difference from
        it for the rest of the run: the object is in equilibrium with the bases it has,
        and the difference is mostly the stages' error since the tare (about 1 µm),
        which a settle to the model's grip would turn into a roll."""
        pol = self.policy
        shift, turn = self._check_hold(p, j, obs)
        if float(np.linalg.norm(shift)) <= pol.replan_shift and abs(turn) <= pol.replan_angle:
            return None
        error = {"error_um": np.round(shift * 1e6, 4).tolist(),
                 "error_deg": round(math.degrees(turn), 5)}
        reason = f"pose error after the {after}"
        assert obs.pose is not None
        held = held_state(p, j, obs.pose, obs.tips, self.plant.position() + self.tare)
        why = ("the plan holds with two fingers there" if held is None
               else f"the run's {pol.max_replans} re-plans are spent"
               if len(self.held_plans) >= pol.max_replans else None)
        if held is not None and why is None:
            try:
                gripped = gripped_at_rotation_force(p.scene, p.task, held)
                new = plan_from_held(p.scene, p.task, gripped)
                gap = next(c.value for c in new.checks if c.rule == "support clearance")
                if gap < pol.replan_support_gap:
                    raise GaveUp(f"the re-plan's supports come within {gap * 1e6:.3g} µm, "
                                 f"below the policy's {pol.replan_support_gap * 1e6:.3g} µm")
            except MicrodexError as e:
                why = str(e)
            else:
                self.held_plans.append(new)
                schedule = np.zeros_like(new.samples.base)
                pair = [held.left - 1, held.right - 1]
                schedule[:, pair] = (held.bases - gripped.bases)[pair]
                self._note("replan", reason=reason, **error,
                           offset_um=np.round(schedule[0] * 1e6, 4).tolist(),
                           phases=[ph.name for ph in new.phases],
                           regrasps=len(new.gait.regrasps))
                return new, schedule
        self._note("replan", reason=reason, **error, failed=why, fallback="correct")
        return None

    def _follow(self, p: Plan, start: int, schedule: Array) -> None:
        """Play `p` from sample `start` to its end with the corrections `schedule`, adding
        to them after each checkpoint phase, or going on with the rest re-planned from the
        held state measured after a rotation or before the place (`_replan_held`)."""
        at, k = start, 0
        while k < len(p.phases):
            ph = p.phases[k]
            k += 1
            end = int(np.searchsorted(p.samples.t, ph.t_end - 1e-12))
            if end <= at:
                continue
            t0 = self.plant.now()
            self._play(p, at, end, schedule)
            self._phase(ph.name, t0, ph.fingers)
            at = end
            theta = float(p.samples.object_pose[end, 2])
            if ph.name in CHECKPOINTS:
                obs = self._look(theta)
                placing = k < len(p.phases) and p.phases[k].name in PLACING
                new = (self._replan_held(p, end, obs, ph.name)
                       if ph.name == "rotate" or placing else None)
                if new is None:
                    self._correct(p, end, obs, schedule)
                else:
                    (p, schedule), at, k = new, 0, 0
            elif ph.name in ("release", "retract"):
                self._check_left(p, end, self._look(theta), ph.name, schedule)

    def _check_left(self, p: Plan, j: int, obs: Observation, phase: str,
                    schedule: Array) -> None:
        """After the release the object must stay where it was put: a rise or a drift is
        a fibre carrying it away. It is then put back and released by the press
        (`ReleaseRecovery`), and the bases go back to the plan's at sample j."""
        shift, _ = self._error(p, j, obs)
        drift = float(np.linalg.norm(shift))
        assert obs.pose is not None
        rise = self.scene.body.lowest_y(obs.pose) - self.scene.substrate.level
        if rise > self.policy.detach_rise or drift > self.policy.max_drift:
            carried = (f"the object moved {drift * 1e6:.3g} µm, its lowest point "
                       f"{rise * 1e6:.3g} µm above the substrate, during the {phase} "
                       f"(t = {obs.t:.3f} s): a fibre carried it")
            if self.policy.recovery is None:
                raise GaveUp(carried)
            self._note("carried", reason=carried)
            try:
                ReleaseRecovery(self, p, j, self.policy.recovery).run(obs, self.borne)
            except GaveUp as e:
                raise GaveUp(f"{carried}; {e}") from None
            self._go(p.samples.base[j] - self.tare + schedule[j], phase)

    def _replan(self, adhesion: float, pickup: tuple[int, ...]) -> tuple[Plan, float]:
        """The plan at the measured adhesion and friction (`measured_friction`); where
        none passes the checks, the plan at the scene's μ, then at the scene's own
        adhesion (the fibres' strength (13a) against the grasp that the lift would have
        needed: the object is already off the substrate), the worst case it was made for.
        Returns the plan and the adhesion it was made at."""
        mu = measured_friction(self.mu, self.scene.contact.friction)
        worst = min(adhesion, self.scene.substrate.adhesion)
        error: PlanningError | None = None
        scene_mu = self.scene.contact.friction
        for tried, friction in dict.fromkeys(((adhesion, mu), (adhesion, scene_mu),
                                              (worst, scene_mu))):
            scene = replace(self.scene, contact=replace(self.scene.contact, friction=friction))
            try:
                return plan_for_adhesion(scene, tried, pickup=pickup), tried
            except PlanningError as e:
                error = e
        raise GaveUp(f"holding the object: {error}")

    def run(self) -> SupervisedRun:
        """Supervise the whole run; a give-up ends it with the axes at rest."""
        stopped = None
        followed = self.plan
        try:
            try:  # the pair that picks up at the scene's (worst-case) adhesion, then at none
                numbers = pickup_fingers(plan_for_adhesion(self.scene,
                                                           self.scene.substrate.adhesion))
                probe = plan_for_adhesion(self.scene, PROBE_ADHESION, pickup=numbers)
            except PlanningError as e:
                raise GaveUp(f"before the grasp: {e}") from None
            fingers = tuple(f - 1 for f in numbers)  # phases number the fingers from 1
            self._tare(probe)
            g0, g1 = _phase_range(probe, "grasp")
            self._go(probe.samples.base[g0] - self.tare, "approach")
            zero = np.zeros_like(probe.samples.base)
            t0 = self.plant.now()
            self._play(probe, g0, g1, zero)
            self._phase("grasp", t0, numbers)
            obs = self._squeeze_to(probe, g1, fingers,
                                   self._look(float(probe.samples.object_pose[g1, 2])))
            obs, cones = self._friction_probe(probe, g1, fingers, obs)
            obs, adhesion = self._lift(probe, g1, fingers, obs, cones)
            followed, adhesion = self._replan(adhesion, numbers)
            self._note("replan", reason="the adhesion met at detachment",
                       adhesion_kPa=round(adhesion / 1e3, 4),
                       friction=followed.scene.contact.friction,
                       grasp_force_uN=round((followed.gait.grasp_force or 0.0) * 1e6, 3),
                       rotation_force_uN=round(followed.scene.task.rotation_force * 1e6, 3))
            _, lift_end = _phase_range(followed, "lift")
            self._go(followed.samples.base[lift_end] - self.tare, "lift", fingers)
            schedule = np.zeros_like(followed.samples.base)
            self._correct(followed, lift_end,
                          self._look(float(followed.samples.object_pose[lift_end, 2])),
                          schedule)
            self._follow(followed, lift_end, schedule)
        except MicrodexError as e:  # a give-up, or a frame the estimator refuses
            stopped = str(e)
            self._note("stop", reason=stopped)
        t, base = self.plant.commanded()
        return SupervisedRun(t, base, tuple(self.phases),
                             tuple(self.log), stopped, followed, tuple(self.held_plans))
