"""Grasp to place (issue 15) against lower bounds computed here from the paper's geometry and
the stage limits alone, not from the planner's pieces or its time law (docs/planner.md,
"Grasp to place: the bound over plans").

Two families of plans of a square lifted, turned in the air by n = ceil(rotation / 90°)
strokes with n - 1 regrasps, and placed (eq. (2), (5)-(7), (10), (13a/b), the regrasp
force peak of §IV.D):

- `sequential_bound`: the planner's family, every piece rest to rest one after the other
  (squeeze, pull-off, rise, relax, strokes, the free finger's approach, the hand-over, the
  replaced finger's retreat, place), at any grasp and rotation force, clearance and park
  distance;
- `contact_bound`: any plan at rest only where a contact changes (the object leaves the
  substrate, a finger lands or leaves), its other moves overlapped and blended.

Each piece's time is the rest-to-rest time of a travel it cannot avoid on its largest axis.
"""

import dataclasses
import math

import numpy as np
import pytest
from test_sim_sequences import EXAMPLES

from microdex.io import load_scene
from microdex.model import Scene
from microdex.planning import plan

QUARTER = math.pi / 2


def rest_to_rest(d: float, v: float, a: float) -> float:
    """Least time to move one axis by d from rest to rest within v and a (bang-coast-bang)."""
    return 2 * math.sqrt(d / a) if d <= v * v / a else d / v + v / a


def stiffness(scene: Scene) -> float:
    """k = 3 E I / H_d³ with I = pi R_d⁴ / 4: the Euler-Bernoulli tip stiffness, eq. (1), (16a)."""
    f = scene.finger
    return 3 * f.young_modulus * math.pi * f.radius**4 / 4 / f.length**3


def largest_force(scene: Scene) -> float:
    """Largest force a fibre may carry: the root stress F H_d R_d / I within R_e (13a), and
    its bending within L/2 (13b)."""
    f = scene.finger
    inertia = math.pi * f.radius**4 / 4
    return min(f.yield_strength * inertia / (f.length * f.radius),
               stiffness(scene) * side(scene) / 2)


def side(scene: Scene) -> float:
    """Edge length L of the square."""
    assert scene.body.shape == "square"
    return float(np.ptp(scene.body.points[:, 0]))


def chord_travel(m: float, turn: float) -> float:
    """Least largest-axis travel of the two bases of a pair whose relative vector, at least m
    long, turns by `turn`: the vector's ends differ by >= 2 m sin(turn / 2) (both lengths >=
    m), one axis carries >= 1/sqrt(2) of it, and the two bases share it."""
    return 2 * m * math.sin(max(turn, 0.0) / 2) / (2 * math.sqrt(2))


def rolling_lag(scene: Scene, bending: float, stroke: float) -> float:
    """Most the pair's relative base vector can turn against the object during a stroke, in
    the object's frame, eq. (10a/b): it points along (L + 2 R_d - 2 e c, t (L - 2 e c)),
    c = 1 / sqrt(1 + t²), and rolling moves t = (y_c2 - y_c1 - 2 R_d dtheta) / L by exactly
    2 R_d stroke / L (6), within |t| <= mu (5)."""
    big_l, r, mu = side(scene), scene.finger.radius, scene.contact.friction
    shift = 2 * r * stroke / big_l
    t = np.linspace(-mu, mu - shift, 4001)
    if not len(t) or shift > 2 * mu:
        return stroke  # beyond (7): no such stroke

    def angle(t: np.ndarray) -> np.ndarray:
        c = 1 / np.sqrt(1 + t * t)
        return np.arctan2(t * (big_l - 2 * bending * c), big_l + 2 * r - 2 * bending * c)

    return float(np.abs(angle(t + shift) - angle(t)).max())


def strokes(rotation: float) -> tuple[int, float]:
    """Number of strokes (each <= 90°, the supports) and the angle of each."""
    n = max(1, math.ceil(abs(rotation) / QUARTER - 1e-9))
    return n, abs(rotation) / n


def pieces(scene: Scene, rotation: float, f_grasp: float, f_rot: float) -> dict[str, float]:
    """The unavoidable largest-axis travel (m) of each rest-to-rest piece of the planner's
    family from the start of the grasp to the end of the place; travels of repeated pieces
    are listed once per repetition under numbered keys."""
    k, big_l, r, mu = stiffness(scene), side(scene), scene.finger.radius, scene.contact.friction
    pull = scene.substrate.adhesion * big_l * scene.body.thickness  # (14)
    circum = big_l / math.sqrt(2)
    n, stroke = strokes(rotation)
    eps = f_rot / k
    out = {"squeeze": f_grasp / k, "pull-off": pull / (2 * k),
           "rise": max(circum - big_l / 2 - pull / (2 * k), 0.0),
           "relax": abs(f_grasp - f_rot) / k, "place": circum - big_l / 2}
    turn = stroke - rolling_lag(scene, eps, stroke)
    reach = circum + r  # a 90° turn sweeps the whole disc: an idle tip waits outside it
    spread = r * stroke  # |y| of a contact along its edge: picked up at mid-edge, rolled
    for j in range(n):
        out[f"stroke {j + 1}"] = chord_travel(big_l + 2 * r - 2 * eps, turn)
        if j == n - 1:
            break
        landed = min(spread + mu * big_l, big_l / 2)  # the new contact within (5) of its partner
        out[f"approach {j + 1}"] = max(reach - math.hypot(big_l / 2 + r, landed), 0.0) \
            / math.sqrt(2) if stroke >= QUARTER - 1e-9 else 0.0
        out[f"hand-over {j + 1}"] = eps / (2 * math.sqrt(1 + mu * mu))
        out[f"retreat {j + 1}"] = max(reach - math.hypot(big_l / 2 + r, min(spread, big_l / 2)),
                                      0.0) / math.sqrt(2) if stroke >= QUARTER - 1e-9 else 0.0
        spread = landed + r * stroke
    return out


def to_rest(d: float, v: float, a: float) -> float:
    """Least time to move one axis by d ending at rest, starting at any speed within v: all
    braking from sqrt(2 a d) for d <= v²/(2a), else cruising at v first."""
    return math.sqrt(2 * d / a) if d <= v * v / (2 * a) else (d - v * v / (2 * a)) / v + v / a


def sequential_bound(scene: Scene, rotation: float, f_grasp: float | None = None,
                     f_rot: float | None = None) -> float:
    """Least grasp-to-place time of the planner's family (each piece rest to rest, in
    sequence), over every grasp force from (2) to (13a) and rotation force up to 3/4 of it
    (the staying finger's peak 4/3 F_r <= F_grasping, §IV.D) that is not given, on a grid
    (for paper_220 the least lies at the least grasp force; a 200 x 400 grid agrees)."""
    v, a = scene.stages.velocity, scene.stages.acceleration
    pull = scene.substrate.adhesion * side(scene) * scene.body.thickness
    top = math.sqrt(max(largest_force(scene) ** 2 - (pull / 2) ** 2, 0.0))
    grasps = [f_grasp] if f_grasp is not None else np.linspace(pull / (2 * scene.contact.friction),
                                                               top, 41)
    best = math.inf
    for fg in grasps:
        cap = 0.75 * fg if strokes(rotation)[0] > 1 else fg
        for fr in [f_rot] if f_rot is not None else np.linspace(cap / 40, cap, 40):
            total = sum(rest_to_rest(d, v, a) for d in pieces(scene, rotation, fg, fr).values())
            best = min(best, total)
    return best


def contact_bound(scene: Scene, rotation: float) -> float:
    """Least grasp-to-place time of any plan at rest only where a contact changes: the squeeze
    before the object leaves the substrate (each pick-up fibre bent by >= F_ad / (2 mu k), (2)),
    entered at any speed (the grasp's start is no contact change: the bases may arrive
    moving, run_in.py) and ending at rest there, and each stroke between two contact
    changes, its pair's relative vector >= L + 2 R_d - 2 e_max long (13a/b) and turning by
    >= the stroke less twice the cone's angle atan(mu) (5).
    The rise, the place, the hand-over and the free fingers' moves are taken as free."""
    v, a = scene.stages.velocity, scene.stages.acceleration
    k, big_l, mu = stiffness(scene), side(scene), scene.contact.friction
    pull = scene.substrate.adhesion * big_l * scene.body.thickness
    n, stroke = strokes(rotation)
    m = big_l + 2 * scene.finger.radius - 2 * largest_force(scene) / k
    return to_rest(pull / (2 * mu * k), v, a) + n * rest_to_rest(
        chord_travel(m, stroke - 2 * math.atan(mu)), v, a)


def g2p(scene: Scene, rotation: float) -> float:
    p = plan(scene, dataclasses.replace(scene.task, rotation=rotation))
    t0, t1 = p.manipulation_span()
    return t1 - t0


CASES = [("paper_220um", 180, {}), ("paper_220um", 360, {}), ("su8_400um", 180, {}),
         ("release_low_adhesion", 180, {}), ("paper_220um", 180, {"rotation_force": 337e-6}),
         ("paper_220um", 180, {"grasp_force": 550e-6, "rotation_force": 400e-6})]


@pytest.mark.parametrize("name,deg,task", CASES)
def test_planner_grasp_to_place_is_above_both_bounds(name: str, deg: int,
                                                    task: dict[str, float]) -> None:
    scene = load_scene(EXAMPLES / f"{name}.toml")
    scene = dataclasses.replace(scene, task=dataclasses.replace(scene.task, **task))
    rotation = math.radians(deg)
    own = sequential_bound(scene, rotation, scene.task.grasp_force, scene.task.rotation_force)
    any_force = sequential_bound(scene, rotation)
    loose = contact_bound(scene, rotation)
    assert loose <= any_force <= own * (1 + 1e-12)
    assert g2p(scene, rotation) >= own


def test_paper_220_bounds() -> None:
    """The planner's family cannot place paper_220 within 1.0 s at any forces; a plan that
    stops only at contact changes is not excluded by this bound."""
    scene = load_scene(EXAMPLES / "paper_220um.toml")
    assert sequential_bound(scene, math.pi) > 1.0
    assert contact_bound(scene, math.pi) < 1.0
    # the figures README.md and docs/planner.md quote (to their 0.01 s)
    task = scene.task
    assert sequential_bound(scene, math.pi) == pytest.approx(1.17, abs=0.005)
    assert sequential_bound(scene, math.pi, task.grasp_force, task.rotation_force) == \
        pytest.approx(1.21, abs=0.005)
    assert contact_bound(scene, math.pi) == pytest.approx(0.33, abs=0.005)


def test_chord_travel_closed_forms() -> None:
    """A 90° turn of a relative vector of length m: each base moves m/2 on one axis at least
    (the pair turning about its midpoint moves each base by exactly m/2 per axis)."""
    assert chord_travel(2.0, QUARTER) == pytest.approx(0.5 * 2.0)
    assert chord_travel(1.0, 0.0) == 0.0
    assert rest_to_rest(1e-4, 1e-3, 1e-2) == pytest.approx(0.2)  # at v²/a both forms agree
    assert rest_to_rest(4e-4, 1e-3, 1e-2) == pytest.approx(0.5)


def test_each_rotation_is_above_its_stroke_bound() -> None:
    """Piece by piece: each planned rotation of paper_220 lasts at least its stroke's
    rest-to-rest time at the scene's rotation force."""
    scene = load_scene(EXAMPLES / "paper_220um.toml")
    p = plan(scene)
    v, a = scene.stages.velocity, scene.stages.acceleration
    travel = pieces(scene, math.pi, scene.task.grasp_force, scene.task.rotation_force)
    turns = [ph.t_end - ph.t_start for ph in p.phases if ph.name == "rotate"]
    assert len(turns) == 2
    assert min(turns) >= rest_to_rest(travel["stroke 1"], v, a)
