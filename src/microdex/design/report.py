"""The design report: every finger design limit of the paper over the object range."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from microdex.design import rules
from microdex.errors import InputError
from microdex.mechanics import pull_off, stiffness
from microdex.mechanics.fibre import fibre_law
from microdex.model import Scene
from microdex.reprs import html_block, html_table, uN


@dataclass(frozen=True)
class Limit:
    """One rule checked against the chosen fingers: value <= limit is satisfied.

    `binding` limits make the verdict; the others (the paper's (16a), (16b) as printed) are
    shown beside it. `message` says what holds: "exceeds" only when the limit is broken.
    """

    rule: str
    equation: str
    value: float
    limit: float
    unit: str
    message: str
    binding: bool = True

    @property
    def ok(self) -> bool:
        return self.value <= self.limit


@dataclass(frozen=True)
class DesignReport:
    """Limits on the fingers for objects of edge side_min..side_max (SI units)."""

    side_min: float
    side_max: float
    contact_area: float
    pull_off: float
    grasp_normal_force_min: float
    grasp_force_min: float
    stiffness: float
    bending_at_grasp: float
    root_stress_at_grasp: float
    fibre_law: str  # the scene's [model] fibre, which gives the two values above
    bending_at_grasp_linear: float
    bending_at_grasp_elastica: float
    tip_rise_at_grasp: float  # the elastica's
    finger_radius: float
    finger_length: float
    finger_radius_max: float
    finger_length_max_deflection: float
    finger_length_max_yield: float
    bending_limit_length: float
    yield_limit_length: float
    rotation_max_without_regrasp: float
    regrasp_feasible: bool
    limits: tuple[Limit, ...]
    cautions: tuple[Limit, ...]

    @property
    def finger_length_max(self) -> float:
        """The paper's admissible fibre length: the smaller of (16a) and (16b) as printed."""
        return min(self.finger_length_max_deflection, self.finger_length_max_yield)

    @property
    def binding_length_constraint(self) -> str:
        """Which of (16a) "deflection" or (16b) "yield" bounds the fibre length."""
        if self.finger_length_max_yield <= self.finger_length_max_deflection:
            return "yield"
        return "deflection"

    @property
    def linear_law_error(self) -> float:
        """How much the linear law overstates the bending at F_grasping against the elastica
        (a fraction: +0.039 for the paper's 450 µN on its 250 µm fibre)."""
        return self.bending_at_grasp_linear / self.bending_at_grasp_elastica - 1

    @property
    def violations(self) -> tuple[Limit, ...]:
        """The binding limits that are broken: what makes the design infeasible."""
        return tuple(lim for lim in self.limits if lim.binding and not lim.ok)

    @property
    def feasible(self) -> bool:
        return not self.violations

    def __repr__(self) -> str:
        verdict = "feasible" if self.feasible else "infeasible: " + ", ".join(
            f"{v.rule} {v.equation}" for v in self.violations)
        return (f"DesignReport({verdict}; objects {_um(self.side_min)}–{_um(self.side_max)}, "
                f"F_grasping ≥ {uN(self.grasp_force_min)}, R_d ≤ {_um(self.finger_radius_max)}"
                f", H_d ≤ {_um(min(self.yield_limit_length, self.bending_limit_length))} "
                f"(beam theory; (16) as printed: {_um(self.finger_length_max)}), "
                f"root stress {self.root_stress_at_grasp / 1e9:.4g} GPa ({self.fibre_law}))")

    def _repr_html_(self) -> str:
        """The verdict and every limit as a table (notebooks)."""
        rows = [(lim.rule, lim.equation, _shown(lim.value, lim.unit),
                 "≤ " + _shown(lim.limit, lim.unit),
                 ("ok" if lim.ok else "VIOLATED") if lim.binding
                 else ("ok" if lim.ok else "exceeded") + " (as printed, not the verdict)")
                for lim in self.limits]
        rows += [(c.rule, c.equation, _shown(c.value, c.unit), "≤ " + _shown(c.limit, c.unit),
                  "caution") for c in self.cautions if not c.ok]
        verdict = "feasible" if self.feasible else "infeasible"
        return html_block(html_table(rows, ("rule", "eq.", "value", "limit", ""),
                                     caption=f"Design: {verdict}"))

    def to_json(self) -> dict[str, Any]:
        """The report with the public JSON keys (micrometres, micronewtons, degrees)."""
        um, uN = 1e6, 1e6

        def limit_json(lim: Limit) -> dict[str, Any]:
            d = asdict(lim)
            d["ok"] = lim.ok
            return d

        return {
            "side_min_um": self.side_min * um,
            "side_max_um": self.side_max * um,
            "contact_area_um2": self.contact_area * um**2,
            "pull_off_uN": self.pull_off * uN,
            "grasp_normal_force_min_uN": self.grasp_normal_force_min * uN,
            "grasp_force_min_uN": self.grasp_force_min * uN,
            "stiffness_N_per_m": self.stiffness,
            "bending_at_grasp_um": self.bending_at_grasp * um,
            "root_stress_at_grasp_GPa": self.root_stress_at_grasp / 1e9,
            "fibre_law": self.fibre_law,
            "bending_at_grasp_linear_um": self.bending_at_grasp_linear * um,
            "bending_at_grasp_elastica_um": self.bending_at_grasp_elastica * um,
            "linear_law_error_percent": self.linear_law_error * 100,
            "tip_rise_at_grasp_um": self.tip_rise_at_grasp * um,
            "finger_radius_um": self.finger_radius * um,
            "finger_length_um": self.finger_length * um,
            "finger_radius_max_um": self.finger_radius_max * um,
            "finger_length_max_um": self.finger_length_max * um,
            "finger_length_max_deflection_um": self.finger_length_max_deflection * um,
            "finger_length_max_yield_um": self.finger_length_max_yield * um,
            "binding_length_constraint": self.binding_length_constraint,
            "finger_length_bending_limit_um": self.bending_limit_length * um,
            "finger_length_yield_limit_um": self.yield_limit_length * um,
            "rotation_max_without_regrasp_deg": math.degrees(self.rotation_max_without_regrasp),
            "regrasp_feasible": self.regrasp_feasible,
            "radius_margin_um": (self.finger_radius_max - self.finger_radius) * um,
            "length_margin_um": (self.finger_length_max - self.finger_length) * um,
            "feasible": self.feasible,
            "limits": [limit_json(lim) for lim in self.limits],
            "violations": [limit_json(lim) for lim in self.violations],
            "cautions": [limit_json(lim) for lim in self.cautions if not lim.ok],
        }


LINEAR_LAW_TOLERANCE = 0.01  # the linear law's bending error above which a caution is shown


def _um(x: float) -> str:
    return f"{x * 1e6:.4g} µm"


def _shown(value: float, unit: str) -> str:
    scale, shown = {"m": (1e6, " µm"), "Pa": (1e-9, " GPa"), "N": (1e6, " µN")}.get(
        unit, (1.0, f" {unit}" if unit else ""))
    return f"{value * scale:.4g}{shown}"


def _limit(rule: str, equation: str, value: float, limit: float, unit: str, what: str,
           bound: str, binding: bool = True) -> Limit:
    """A limit whose message says "`what` exceeds `bound`" or "`what` is within `bound`"."""
    verb = "is within" if value <= limit else "exceeds"
    return Limit(rule, equation, value, limit, unit, f"{what} {verb} {bound}", binding)


def design(scene: Scene) -> DesignReport:
    """Check the scene's fingers against (2), (3), (5)-(8), (13)-(17) over its object range.

    The verdict follows the root stress (13a) and bending (13b) of the scene's fibre law at
    F_grasping, as the planner and the simulator compute them; the paper's (16a), (16b) as
    printed are reported beside it. The range is `[design]` when given, else the scene's own
    object (its shortest and longest edges). The pull-off is that of the widest face,
    eq. (14): side_max x thickness.
    """
    f, mu = scene.finger, scene.contact.friction
    if scene.design_range is not None:
        side_min, side_max = scene.design_range.side_min, scene.design_range.side_max
    else:
        side_min = float(scene.body.edge_lengths.min())
        side_max = float(scene.body.edge_lengths.max())
    area = side_max * scene.body.thickness
    f_ad = pull_off(scene.substrate.adhesion, area)
    f_grasp = rules.grasp_force_min(f_ad, mu)
    if not f_grasp > 0:
        raise InputError("contact.substrate_adhesion", scene.substrate.adhesion,
                         "must be positive to design: rules (13)-(16) size the fingers for "
                         "the grasp force its pull-off needs")
    k = stiffness(f)
    linear, elastic = fibre_law(f, "linear"), fibre_law(f, "elastica")
    law = elastic if scene.model.fibre == "elastica" else linear
    bend_lin, bend_el = float(linear.bending(f_grasp)), float(elastic.bending(f_grasp))
    law_error = bend_lin / bend_el - 1
    r_max = rules.finger_radius_max(mu, side_min)
    h_defl = rules.finger_length_max_deflection(f.young_modulus, f.radius, side_max, f_grasp)
    h_yield = rules.finger_length_max_yield(f.yield_strength, f.radius, f_grasp)
    h_bend13 = rules.bending_limit_length(f.young_modulus, f.radius, side_max, f_grasp)
    h_yield13 = rules.yield_limit_length(f.yield_strength, f.radius, f_grasp)
    rot_max = rules.rotation_max_without_regrasp(mu, side_min, f.radius)
    regrasp_radius_max = side_min * mu
    sigma = float(law.root_stress(law.bending(f_grasp)))
    bend, bend_max = float(law.bending(f_grasp)), side_max / 2
    at = f"at F_grasping = {f_grasp * 1e6:.4g} µN ({law.kind} law)"
    limits = (
        _limit("finger radius", "(17)", f.radius, r_max, "m",
               f"finger radius {_um(f.radius)}", f"μ·L_min/π = {_um(r_max)}, eq. (17)"),
        _limit("regrasp", "(8)", f.radius, regrasp_radius_max, "m",
               f"finger radius {_um(f.radius)}", f"L_min·μ = {_um(regrasp_radius_max)}: "
               "finger gaiting " + ("possible" if f.radius <= regrasp_radius_max
                                    else "impossible") + ", eq. (8)"),
        _limit("root stress at F_grasping", "(13a)", sigma, f.yield_strength, "Pa",
               f"root stress {sigma / 1e9:.4g} GPa {at}",
               f"R_e = {f.yield_strength / 1e9:.4g} GPa, eq. (13a): σ = 4FH/(πR³) allows "
               f"H_d ≤ {_um(h_yield13)} (the paper's (16b) as printed: {_um(h_yield)})"),
        _limit("bending at F_grasping", "(13b)", bend, bend_max, "m",
               f"bending {_um(bend)} {at}",
               f"L_max/2 = {_um(bend_max)}, eq. (13b): k = 3EI/H³ allows H_d ≤ "
               f"{_um(h_bend13)} (the paper's (16a) as printed: {_um(h_defl)})"),
        _limit("finger length (deflection), as printed", "(16a)", f.length, h_defl, "m",
               f"finger length {_um(f.length)}",
               f"the paper's deflection limit {_um(h_defl)}, eq. (16a) as printed "
               "(shown beside the verdict, which follows (13b))", binding=False),
        _limit("finger length (yield), as printed", "(16b)", f.length, h_yield, "m",
               f"finger length {_um(f.length)}",
               f"the paper's yield limit {_um(h_yield)}, eq. (16b) as printed "
               "(shown beside the verdict, which follows (13a))", binding=False),
    )
    cautions = (
        Limit("linear fibre law at F_grasping", "(1)", law_error, LINEAR_LAW_TOLERANCE, "",
              f"at {f_grasp * 1e6:.4g} µN the linear law bends the fibre {_um(bend_lin)}, "
              f"the elastica {_um(bend_el)} ({law_error * 100:+.3g} %): choose the elastica "
              "(model.fibre = \"elastica\")"),
    )
    return DesignReport(
        side_min=side_min, side_max=side_max, contact_area=area, pull_off=f_ad,
        grasp_normal_force_min=rules.grasp_normal_force_min(f_ad, mu),
        grasp_force_min=f_grasp, stiffness=k, bending_at_grasp=bend, root_stress_at_grasp=sigma,
        fibre_law=law.kind, bending_at_grasp_linear=bend_lin, bending_at_grasp_elastica=bend_el,
        tip_rise_at_grasp=float(elastic.rise(bend_el)),
        finger_radius=f.radius, finger_length=f.length,
        finger_radius_max=r_max, finger_length_max_deflection=h_defl,
        finger_length_max_yield=h_yield, bending_limit_length=h_bend13,
        yield_limit_length=h_yield13, rotation_max_without_regrasp=rot_max,
        regrasp_feasible=rules.regrasp_feasible(f.radius, side_min, mu),
        limits=limits, cautions=cautions,
    )
