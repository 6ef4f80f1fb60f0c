"""Readable terminal tables (rich) of reports."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from rich.console import Console
from rich.table import Table

if TYPE_CHECKING:
    from microdex.design import DesignReport
    from microdex.planning import Plan


@dataclass(frozen=True)
class Printable:
    """A rich table with its caption lines, printed together."""

    table: Table
    notes: tuple[str, ...] = ()

    def print(self, console: Console | None = None) -> None:
        c = console or Console()
        c.print(self.table)
        for note in self.notes:
            c.print(note)


def design_table(r: DesignReport) -> Printable:
    """The design report as a table: each limit, its equation, value, margin."""
    t = Table(title=f"Finger design for objects {r.side_min * 1e6:.4g}-{r.side_max * 1e6:.4g} µm")
    t.add_column("quantity")
    t.add_column("eq.")
    t.add_column("value", justify="right")
    rows = [
        ("pull-off of the widest face", "(14)", f"{r.pull_off * 1e6:.4g} µN"),
        ("normal force per finger", "(2)", f"≥ {r.grasp_normal_force_min * 1e6:.4g} µN"),
        ("grasping force per finger", "(3)", f"≥ {r.grasp_force_min * 1e6:.4g} µN"),
        ("finger stiffness k", "(1)", f"{r.stiffness:.4g} N/m"),
        ("bending at F_grasping", "(13b)", f"{r.bending_at_grasp * 1e6:.4g} µm ({r.fibre_law})"),
        ("linear law's bending error at F_grasping", "(1)",
         f"{r.linear_law_error * 100:+.3g} % (elastica "
         f"{r.bending_at_grasp_elastica * 1e6:.4g} µm)"),
        ("finger radius max", "(17)", f"{r.finger_radius_max * 1e6:.4g} µm"),
        ("root stress at F_grasping", "(13a)",
         f"{r.root_stress_at_grasp / 1e9:.4g} GPa ({r.fibre_law})"),
        ("finger length max, beam theory (bending)", "(13b)",
         f"{r.bending_limit_length * 1e6:.4g} µm"),
        ("finger length max, beam theory (stress)", "(13a)",
         f"{r.yield_limit_length * 1e6:.4g} µm"),
        ("finger length max (deflection), as printed", "(16a)",
         f"{r.finger_length_max_deflection * 1e6:.4g} µm"),
        ("finger length max (yield), as printed", "(16b)",
         f"{r.finger_length_max_yield * 1e6:.4g} µm"),
        ("binding length constraint, as printed", "(16)", r.binding_length_constraint),
        ("rotation without regrasp (smallest)", "(7)",
         f"{r.rotation_max_without_regrasp * 180 / 3.141592653589793:.4g}°"),
        ("regrasp feasible", "(8)", "yes" if r.regrasp_feasible else "no"),
    ]
    for row in rows:
        t.add_row(*row)
    for lim in r.limits:
        mark = ("[green]ok[/]" if lim.ok else "[red]VIOLATED[/]" if lim.binding
                else "[yellow]exceeded[/]")
        scale, unit = {"m": (1e6, " µm"), "Pa": (1e-9, " GPa")}.get(lim.unit, (1.0, ""))
        t.add_row(f"chosen {lim.rule}", lim.equation,
                  f"{lim.value * scale:.4g} ≤ {lim.limit * scale:.4g}{unit} {mark}")
    verdict = "[green]feasible[/]" if r.feasible else "[red]infeasible[/]"
    notes = [f"Design: {verdict}"]
    notes += [f"[red]violation[/] {v.message}" for v in r.violations]
    notes += [f"[yellow]as printed[/] {lim.message}" for lim in r.limits
              if not lim.binding and not lim.ok]
    notes += [f"[yellow]caution[/] {c.message}" for c in r.cautions if not c.ok]
    return Printable(t, tuple(notes))


def plan_tables(plan: Plan) -> list[Printable]:
    """The plan's phase table and its checks."""
    phases = Table(title="Plan phases")
    for col in ("phase", "t start (s)", "t end (s)", "fingers"):
        phases.add_column(col)
    for p in plan.phases:
        phases.add_row(p.name, f"{p.t_start:.3f}", f"{p.t_end:.3f}",
                       ", ".join(str(f) for f in p.fingers) or "-")
    checks = Table(title="Checks")
    for col in ("rule", "eq.", "value", "limit", ""):
        checks.add_column(col)
    for c in plan.checks:
        scale, unit = c.display()
        rel = "≤" if c.upper else "≥"
        verdict = ("[green]ok[/]" if c.ok else "[yellow]WARNING[/]" if c.warning
                   else "[red]NO[/]")
        checks.add_row(c.rule, c.equation, f"{c.value * scale:.4g}{unit}",
                       f"{rel} {c.limit * scale:.4g}{unit}", verdict)
    t0, t1 = plan.manipulation_span()
    ranges = ", ".join(f"{k} {v['x_um']:.0f}×{v['y_um']:.0f} µm" for k, v in plan.ranges().items())
    gait = plan.gait
    swaps = "; ".join(f"{r.new} takes over from {r.replaces} at {r.theta_deg:.0f}°"
                      for r in gait.regrasps)
    notes = (
        f"pick-up with fingers {gait.pickup[0]} and {gait.pickup[1]}"
        + (f" on edges {pair.edges[0]} and {pair.edges[1]} (normals "
           f"{pair.angle_deg:.4g}° apart)" if (pair := gait.grip_pair) else "")
        + (f"; {swaps}" if swaps else ""),
        f"execution time {plan.execution_time_s:.2f} s (lower bound from the stage limits "
        f"{plan.execution_time_lower_bound_s:.2f} s); grasp to place {t1 - t0:.2f} s",
        f"manipulation range (x×y): {ranges}",
        *(f"WARNING {c.rule} {c.equation}: {c.message()}" for c in plan.checks
          if c.warning and not c.ok),
    )
    return [Printable(phases), Printable(checks, notes)]
