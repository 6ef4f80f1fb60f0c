"""Recovery when a fibre carries the released object away (issue 13).

After a release the camera may show the object moved, a fibre still on one of its faces: the
fibre's pull-off A_fo (in the camera's units, c A_fo with c = E_nominal / E) was beyond what
the face held. Where the substrate holds the top fibre's vertical pull-off, A_fo <= A_so
(f_ad >= A_fo / S, docs/planner.md (R3)), the press releases the object: with the top edge
pressed by P, each side pull-off stays in the pressed face's cone, A_fo <= mu_s (A_so + P)
(eq. (14)), and the top fibre leaves last, vertically. An attempt:

1. the top finger (the plan's free finger) lifts off if it is on the object;
2. the stuck fibres push the object back down and to its planned position, a frame after
   each move (the object slides on the substrate once the push passes its cone);
3. the top finger comes down on the middle of the top edge and presses with P, where
   mu_s (A_so + P) = `PRESS_MARGIN` T, T the largest pull seen on a stuck fibre (it is
   below that fibre's pull-off, which it did not reach) or what the planned release held,
   mu_s (A_so + P_plan), if more (the pull-off passed it); at most the largest force any
   fibre of this run has already borne (the same fibres, so no bending beyond what they
   took);
4. the stuck fibres open along their faces' normals a step a frame until their tips are
   seen off the object; the object moving again ends the attempt, with a larger T;
5. the top finger lifts off; the object must be seated where it was put.

At most `attempts` attempts; then the run stops in one line, every axis at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from microdex.closedloop.observe import Observation
from microdex.closedloop.replan import holding_fingers
from microdex.mechanics.geometry import closest_point
from microdex.model import FINGER_COUNT
from microdex.planning import Plan
from microdex.planning.release import PRESS_MARGIN, press_force, release_strategy

if TYPE_CHECKING:
    from microdex.closedloop.supervisor import Supervisor

__all__ = ["RecoveryPolicy", "ReleaseRecovery", "outline_distance"]

Array = NDArray[np.float64]
UP = np.array([0.0, 1.0])


@dataclass(frozen=True)
class RecoveryPolicy:
    """The recovery's tolerances and limits (SI)."""

    attempts: int = 3  # press releases tried before the run stops
    contact_gap: float = 1.0e-6  # m: a tip nearer the object's outline than R_d + this touches
    place_tolerance: float = 2.0e-6  # m of position error left after putting it back
    place_moves: int = 12  # frames to put it back at most
    hold_tolerance: float = 1.0e-6  # m the object may move while a fibre opens
    open_step: float = 1.0e-6  # m a stuck fibre opens between two frames
    approach_gap: float = 5e-6  # m above the top edge from which the top finger comes down


def outline_distance(points: Array, tip: Array) -> tuple[float, Array]:
    """Signed distance from `tip` to the outline of the convex polygon `points` (n, 2) in W,
    either orientation, and the outward normal at the outline's nearest point
    (`mechanics.geometry.closest_point`)."""
    x, y = points[:, 0], points[:, 1]
    clockwise = float(x @ np.roll(y, -1) - y @ np.roll(x, -1)) < 0  # twice the signed area
    c = closest_point(points[::-1] if clockwise else points, tip)
    return c.signed_distance, c.normal


class ReleaseRecovery:
    """Puts a carried-away object back and releases it with the press (module steps), on
    the supervisor's plant, frames and log."""

    def __init__(self, sup: Supervisor, p: Plan, j: int,
                 policy: RecoveryPolicy | None = None) -> None:
        self.sup = sup
        self.plan = p
        self.j = j
        self.policy = policy or RecoveryPolicy()
        self.scene = p.scene
        self.k = sup.law.k
        self.radius = self.scene.finger.radius
        self.target = np.asarray(p.samples.object_pose[j, :2], dtype=float)
        self.theta = float(p.samples.object_pose[j, 2])
        self.top = _free_finger(p)
        self.mu_s = self.scene.substrate.friction
        self.a_so = self.scene.substrate_pull_off()  # at the adhesion the plan was made for

    # -- what a frame shows ------------------------------------------------------------------

    def _outline(self, obs: Observation) -> Array:
        assert obs.pose is not None
        return obs.pose.to_world(self.scene.body.points)

    def stuck(self, obs: Observation) -> dict[int, Array]:
        """The fibres but the top finger seen on the object that the plan has free at sample
        j, each with the outward normal of the face it is on."""
        outline = self._outline(obs)
        planned = holding_fingers(self.plan, self.j)
        found = {}
        for i in range(FINGER_COUNT):
            if i == self.top or obs.lost[i] or i in planned:
                continue
            dist, normal = outline_distance(outline, obs.tips[i])
            if dist < self.radius + self.policy.contact_gap:
                found[i] = normal
        return found

    def _touching(self, obs: Observation, i: int) -> bool:
        dist, _ = outline_distance(self._outline(obs), obs.tips[i])
        return dist < self.radius + self.policy.contact_gap

    def _rise(self, obs: Observation) -> float:
        assert obs.pose is not None
        return self.scene.body.lowest_y(obs.pose) - self.scene.substrate.level

    def _error(self, obs: Observation) -> Array:
        assert obs.pose is not None
        return np.array([obs.pose.x, obs.pose.y]) - self.target

    # -- the moves ---------------------------------------------------------------------------

    def _move(self, moves: dict[int, Array], holding: tuple[int, ...]) -> Observation:
        base = self.sup.plant.position()
        for i, d in moves.items():
            base[i] = base[i] + d
        self.sup._go(base, "recover", holding)
        return self.sup._look(self.theta)

    def _relax_top(self, obs: Observation, stuck: tuple[int, ...]) -> Observation:
        """The top finger, if it presses the object, back to the plan's press: it stays on
        the top edge (its pull-off holds it there), and the object slides back under it."""
        if obs.lost[self.top] or not self._touching(obs, self.top):
            return obs
        push = -float(obs.forces[self.top] @ UP)
        planned = -float(self.plan.samples.force[self.j, self.top] @ UP)
        if push <= planned:
            return obs
        return self._move({self.top: UP * (push - planned) / self.k}, stuck)

    def _put_back(self, obs: Observation, stuck: dict[int, Array], cap: float
                  ) -> Observation:
        """The stuck fibres push the object onto the substrate and back to its planned
        position, each along its face's normal by the error seen, a frame after each move:
        the object slides once the push passes the friction that holds it, by at most the
        last move, so it never overshoots by more than one error. No fibre pushes beyond
        `cap`."""
        pol = self.policy
        for _ in range(pol.place_moves):
            err = self._error(obs)
            rise = self._rise(obs)
            seat = -UP * rise if rise > self.sup.policy.detach_rise else np.zeros(2)
            if abs(float(err[0])) <= pol.place_tolerance and not seat.any():
                return obs
            for i, n in stuck.items():
                if -float(obs.forces[i] @ n) > cap:
                    raise self._gave_up(f"finger {i + 1} cannot push it back within the "
                                        f"fibres' limit, {cap * 1e6:.4g} µN")
            push = {i: seat - n * float(np.array([err[0], 0.0]) @ n)
                    for i, n in stuck.items()}
            self.sup._note("recover_place", error_um=np.round(err * 1e6, 4).tolist(),
                           rise_um=round(rise * 1e6, 4),
                           move_um={str(i + 1): np.round(m * 1e6, 4).tolist()
                                    for i, m in push.items()})
            obs = self._move(push, tuple(stuck))
        err = self._error(obs)
        if abs(float(err[0])) > pol.place_tolerance or self._rise(obs) > \
                self.sup.policy.detach_rise:
            raise self._gave_up(f"could not put it back: {abs(err[0]) * 1e6:.3g} µm off after "
                                f"{pol.place_moves} moves")
        return obs

    def _press(self, obs: Observation, press: float, stuck: tuple[int, ...]) -> Observation:
        """The top finger onto the top edge (its middle, if it is not on it yet), pressing
        with `press` (N)."""
        outline = self._outline(obs)
        dist, normal = outline_distance(outline, obs.tips[self.top])
        if obs.lost[self.top] or dist >= self.radius + self.policy.contact_gap \
                or normal[1] < math.cos(math.radians(10.0)):
            a, b = _top_edge(outline)
            tip = (a + b) / 2 + UP * self.radius
            above = tip + UP * self.policy.approach_gap - self.sup.tare[self.top]  # tip = B + c
            here = self.sup.plant.position()[self.top]
            clear = max(float(here[1]), float(above[1]))
            for goal in (np.array([here[0], clear]), np.array([above[0], clear]), above):
                obs = self._move({self.top: goal - self.sup.plant.position()[self.top]}, stuck)
        for _ in range(2):  # down to the press, then one correction from the frame
            short = press + float(obs.forces[self.top] @ UP)  # the object's push is -P in y
            if abs(short) <= self.sup.policy.force_tolerance * press:
                break
            obs = self._move({self.top: -UP * short / self.k}, stuck)
        self.sup._note("recover_press", press_uN=round(press * 1e6, 3),
                       seen_uN=round(-float(obs.forces[self.top] @ UP) * 1e6, 3))
        return obs

    def _open(self, obs: Observation, stuck: dict[int, Array], holding: tuple[int, ...]
              ) -> tuple[Observation, bool, float]:
        """Move the fibres `stuck` away along their directions a step a frame until each is
        seen off the object, the fingers `holding` still. Returns the last frame, whether
        the object held still, and the largest pull seen on a leaving fibre (N)."""
        pol = self.policy
        assert obs.pose is not None
        start = np.array([obs.pose.x, obs.pose.y])
        pull = 0.0
        left = dict(stuck)
        # first, in one move, as far as the fibres push the object (to no force)
        unload = {i: n * max(-float(obs.forces[i] @ n), 0.0) / self.k for i, n in left.items()}
        if any(d.any() for d in unload.values()):
            obs = self._move(unload, holding)
        travel = 0.0
        # a fibre cannot pull harder than its pull-off nor bend beyond (13a)
        longest = self.sup.force_limit / self.k
        while left:
            obs = self._move({i: n * pol.open_step for i, n in left.items()},
                             (*holding, *left))
            travel += pol.open_step
            assert obs.pose is not None
            for i, n in list(left.items()):
                pull = max(pull, float(obs.forces[i] @ n))
                if not obs.lost[i] and not self._touching(obs, i):
                    del left[i]
            moved = float(np.linalg.norm(np.array([obs.pose.x, obs.pose.y]) - start))
            if moved > pol.hold_tolerance or self._rise(obs) > self.sup.policy.detach_rise:
                return obs, False, pull
            if left and travel > longest:
                raise self._gave_up(f"finger {min(left) + 1} still on it after "
                                    f"{travel * 1e6:.3g} µm of opening")
        return obs, True, pull

    def _gave_up(self, why: str) -> Exception:
        from microdex.closedloop.supervisor import GaveUp

        return GaveUp(f"recovering the released object: {why}")

    # -- the attempts ------------------------------------------------------------------------

    def run(self, obs: Observation, borne: float) -> Observation:
        """Recover from the frame `obs` that shows the object carried away, `borne` (N) the
        largest force a fibre was seen to bear so far in the run; the frame after the
        release that held, or GaveUp."""
        pol = self.policy
        stuck = self.stuck(obs)
        if not stuck:
            if not obs.lost[self.top] and self._touching(obs, self.top):
                raise self._gave_up(f"finger {self.top + 1}, the top finger, holds it: its "
                                    f"pull-off is beyond the face's hold (docs/planner.md (R3))")
            raise self._gave_up("no fibre is seen on it")
        # the pull-off passed what the planned release holds, mu_s (A_so + P) (14)
        planned = press_force(self.scene) if release_strategy(self.scene) == "press" else 0.0
        pull = max([self.mu_s * (self.a_so + planned)]
                   + [float(obs.forces[i] @ n) for i, n in stuck.items()])
        # the fibres have borne this in this run: the press never bends one further
        cap = min(borne, self.sup.force_limit)
        press = 0.0
        for attempt in range(1, pol.attempts + 1):
            need = PRESS_MARGIN * pull / self.mu_s - self.a_so  # mu_s (A_so + P) = 2 T, (14)
            if press >= cap:
                break
            press = min(max(need, 1.5 * press, 0.1 * pull), cap)
            self.sup._note("recover", attempt=attempt,
                           fingers=[i + 1 for i in sorted(stuck)],
                           pull_uN=round(pull * 1e6, 3), press_uN=round(press * 1e6, 3),
                           cap_uN=round(cap * 1e6, 3))
            obs = self._relax_top(obs, tuple(stuck))
            obs = self._put_back(obs, stuck, cap)
            obs = self._press(obs, press, tuple(stuck))
            obs, held, seen = self._open(obs, stuck, (self.top,))
            pull = max(pull, seen)
            if not held:
                stuck = self.stuck(obs) or stuck
                continue
            # the top finger leaves last, straight up: its pull-off is vertical (R3)
            obs, held, _ = self._open(obs, {self.top: UP}, ())
            if not held:
                raise self._gave_up("the top finger's pull-off lifted it (it holds only if "
                                    "f_ad >= A_fo/S, docs/planner.md (R3))")
            err = float(np.linalg.norm(self._error(obs)))
            if err > self.sup.policy.max_drift:
                raise self._gave_up(f"it is {err * 1e6:.3g} µm off after the release")
            self.sup._note("recovered", attempt=attempt, error_um=round(err * 1e6, 4))
            return obs
        raise self._gave_up(f"still carried after {pol.attempts} attempts, pressing up to "
                            f"{press * 1e6:.4g} µN (the fibres' limit {cap * 1e6:.4g} µN)")


def _top_edge(outline: Array) -> tuple[Array, Array]:
    """The ends of the edge of `outline` whose outward normal points most nearly up."""
    centre = outline.mean(axis=0)
    best, ends = -math.inf, (outline[0], outline[1])
    for a, b in zip(outline, np.roll(outline, -1, axis=0), strict=True):
        mid = (a + b) / 2
        up = float((mid - centre)[1]) / float(np.linalg.norm(mid - centre))
        if up > best:
            best, ends = up, (a, b)
    return ends


def _free_finger(p: Plan) -> int:
    """The finger (from 0) that does not hold the object when the plan places it."""
    for ph in p.phases:
        if ph.name == "place" and len(ph.fingers) == 2:
            (free,) = set(range(FINGER_COUNT)) - {f - 1 for f in ph.fingers}
            return free
    from microdex.closedloop.supervisor import GaveUp

    raise GaveUp("recovering the released object: the plan places it with no free finger")
