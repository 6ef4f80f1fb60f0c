"""`microdex campaign SCENE`: the command-line face of `run_campaign`."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import typer

if TYPE_CHECKING:
    from microdex.campaign.results import CampaignResult
    from microdex.campaign.signals import StopSignals

__all__ = ["campaign"]

_VARY = typer.Option([], "--vary", help="NAME=DIST, repeatable: friction=uniform:0.25:0.4, "
                     "young_modulus=uniform:200GPa:600GPa, stage_noise=1.5µm, "
                     "radius=normal:3.5µm:0.2µm.")
_SWEEP = typer.Option([], "--sweep", help="NAME=FROM:TO:STEPS (or NAME=V1,V2,...), one or "
                      "two: calibration_error=0µm:20µm:5.")


def campaign(
    scene: str = typer.Argument(..., help="Scene file (with an optional campaign table) "
                                "or campaign file (scene = \"...\")."),
    trials: int | None = typer.Option(None, "--trials", help="Trials (per sweep cell); "
                                      "default: the file's, else 100."),
    seed: int | None = typer.Option(None, "--seed", help="Seed; default: the file's, else 0."),
    vary: list[str] = _VARY,
    sweep: list[str] = _SWEEP,
    scheduler: str = typer.Option("", "--scheduler", help="Address of a Dask distributed "
                                  "scheduler (tcp://host:8786); default: local processes."),
    workers: int = typer.Option(0, "--workers", help="Local worker processes "
                                "(default 0 = all cores; 1 runs inline)."),
    output: str = typer.Option("", "-o", "--output", help="Output folder; default "
                               "campaign-<scene name>."),
    resume: bool = typer.Option(False, "--resume", help="Keep the trials already in the "
                                "output folder (same spec, also those of a killed campaign) "
                                "and run only the missing ones."),
) -> None:
    """Robustness campaign: simulate the nominal plan under perturbed physics, many times."""
    from microdex.campaign.signals import StopSignals
    from microdex.cli.errors import one_line_errors
    from microdex.errors import InputError
    from microdex.io.text_input import path_text

    stop = StopSignals()  # SIGTERM and SIGHUP stop the campaign as Ctrl-C does
    with one_line_errors(), stop:
        if workers < 0:
            raise InputError("--workers", workers, "must be >= 0")
        try:
            out, result = _run(stop, scene, trials, seed, vary, sweep, scheduler, workers,
                               output, resume)
        except KeyboardInterrupt:  # before the trials ran (or after: their parts are kept)
            typer.echo("interrupted: nothing more written (the finished trials, if any, "
                       "are kept for --resume)", err=True)
            raise typer.Exit(stop.exit_code) from None
        typer.echo(result.describe())
        typer.echo(f"written to {path_text(out)}/ (results.parquet, summary.json, "
                   "campaign.html)")
    if result.interrupted or stop.signum is not None:
        raise typer.Exit(stop.exit_code)


def _run(stop: StopSignals, scene: str, trials: int | None, seed: int | None,
         vary: list[str], sweep: list[str], scheduler: str, workers: int, output: str,
         resume: bool) -> tuple[Path, CampaignResult]:
    """The campaign into its folder, its report drawn by a `ReportProcess` started once the
    inputs are read (a bad one is refused without waiting for it): the folder and the
    result."""
    from microdex.campaign.execute import check_local_workers
    from microdex.campaign.folder import CampaignFolder
    from microdex.campaign.report_process import ReportProcess
    from microdex.campaign.run import run_campaign
    from microdex.campaign.signals import held
    from microdex.campaign.source import load_campaign
    from microdex.campaign.spec import parse_options
    from microdex.io.text_input import path_text

    if not scheduler:
        check_local_workers(workers or None)
    src = load_campaign(scene)
    v, s = parse_options(vary, sweep)
    spec = src.spec.with_overrides(trials=trials, seed=seed, vary=v, sweep=s)
    out = Path(output or f"campaign-{src.path.stem}")
    typer.echo(f"campaign: {spec.total_trials} trials of {path_text(src.scene_path)} "
               f"(seed {spec.seed}), output {path_text(out)}", err=True)
    with ReportProcess() as report, CampaignFolder.open(  # the report's libraries load now
            out, spec, resume=resume, scene=str(src.scene_path), nominal=src.scene) as folder:
        for cut in folder.cut_short:
            typer.echo(f"resume: {path_text(cut)} is cut short (a crash while it was "
                       "written): its trials run again", err=True)
        result = run_campaign(src.scene, spec, workers=workers or None,
                              scheduler=scheduler or None, progress=True,
                              resume=folder.resumed, on_rows=folder.append)
        result = replace(result, scene_name=path_text(src.scene_path))
        with held() as late:  # the final files are written whatever signal comes now
            folder.finish(result, figures=False)  # the tables first: no report without them
            if result.completed:
                report.send(result, folder.path)
                report.wait()
        if late and stop.signum is None:  # the files are complete; the signal still counts
            stop.signum = late[0]
    return out, result
