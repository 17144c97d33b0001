"""The ``gearpi`` command line (typer). Errors in input end in one line on stderr, exit 2.

Help texts are rich markup: a literal ``[`` is written ``\\[`` (``\\[physical]``), or rich
takes ``[physical]`` for a style tag and drops it."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from . import __version__
from .config import ConfigError, load_config
from .io import ResultError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Response PDF of a spur gear pair under filtered noise: path integration (PI), "
    "Monte Carlo (MCS) and the deterministic dynamics.",
)

ConfigArg = Annotated[Path, typer.Argument(
    help="TOML configuration file (its keys: the configuration reference of the docs).")]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a config key: section.key=value (repeatable)."),
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]


def fail(message: str, code: int = 2):
    """Print one line to stderr and exit (code 2: bad input).

    Parameters
    ----------
    message : str
        The error; only its first line is printed (``"error"`` if empty).
    code : int, optional
        The exit code: 2 bad input, 3 refused by a guard, 1 failed, 130/143 interrupted.

    Raises
    ------
    typer.Exit
        Always, with ``code``.
    """
    typer.echo(message.splitlines()[0] if message else "error", err=True)
    raise typer.Exit(code)


def _config(path: Path, overrides):
    """The config, or one line and exit 2; a plausibility warning (SI input that looks like a
    unit mistake) is one line ``warning: ...`` on stderr."""
    import warnings

    from .model.physical import PlausibilityWarning

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PlausibilityWarning)
            cfg = load_config(path, overrides or ())
    except ConfigError as err:
        fail(str(err))
    for w in caught:
        if issubclass(w.category, PlausibilityWarning):
            typer.echo(f"warning: {w.message}", err=True)
        else:
            warnings.warn(w.message, w.category, stacklevel=2)
    return cfg


def _version(value: bool):
    if value:
        typer.echo(f"gearpi {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show version.")
    ] = False,
):
    """gearpi: stochastic dynamics of gears."""


@app.command()
def run(
    config: ConfigArg,
    output: Annotated[Path, typer.Option("--output", "-o", help="Result NetCDF file.")],
    method: Annotated[str, typer.Option(help="pi (path integration) or mcs (Monte Carlo).")]
    = "pi",
    set_: SetOpt = None,
    workers: Annotated[
        int | None, typer.Option(help="MCS: run chunks on a local dask cluster of N workers.")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="MCS: address of an existing dask scheduler.")
    ] = None,
    quiet: QuietOpt = False,
    units: Annotated[str, typer.Option(
        help="Units of the written result: model (dimensionless, the default) or physical "
        "(µm, mm/s, ms, N m; needs a \\[physical] section, docs/physical.md).")] = "model",
    checkpoint: Annotated[Path | None, typer.Option(
        help="Folder for checkpoints (written atomically; removed once the result is "
        "written). SIGINT/SIGTERM write a final one and exit 130/143.")] = None,
    checkpoint_every: Annotated[str, typer.Option(
        help="Checkpoint every N steps (PI) / chunks (MCS), or every '30s', '5m'.")] = "60s",
    resume: Annotated[bool, typer.Option(
        help="Continue from the checkpoint in --checkpoint DIR (identical result).")] = False,
    allow_loss: Annotated[bool, typer.Option(
        help="Accept a result that lost more than 1e-2 of the probability through a face "
        "(a warning instead of an error).")] = False,
):
    """Evolve the response PDF from the initial PDF and write the result file. Exit codes:
    2 bad input, 3 stopped by a guard (probability loss, NaN/Inf), 1 a failed write, 130/143
    interrupted (after a final checkpoint)."""
    from .api import METHODS
    from .io import write_result

    if method not in METHODS:
        fail(f"--method = {method!r}: allowed: {', '.join(METHODS)}")
    if units not in ("model", "physical"):
        fail(f"--units = {units!r}: allowed: model, physical")
    cfg = _config(config, set_)
    if units == "physical" and cfg.physical is None:
        fail(f"--units = 'physical': {config} has no [physical] section; allowed: model")
    options = {}
    if workers is not None or scheduler is not None:
        if method != "mcs":
            fail("--workers/--scheduler apply to --method mcs only")
        if workers is not None and workers < 1:
            fail(f"--workers = {workers}: must be >= 1")
        options = {"workers": workers, "scheduler": scheduler}
    ck = _checkpointer(cfg, method, checkpoint, checkpoint_every, resume)
    ds = _solve_guarded(cfg, method, ck, allow_loss, progress=not quiet, **options)
    if units == "physical":
        from .units import to_physical

        ds = to_physical(ds)
    try:
        write_result(ds, output)
    except OSError as err:
        kept = f"; checkpoint kept in {ck.path}" if ck.exists() else ""
        fail(f"write error: {output}: {err.strerror or err}{kept}", 1)
    ck.remove()
    if not quiet:
        typer.echo(f"wrote {output}")


def _checkpointer(cfg, method: str, folder: Path | None, every: str, resume: bool):
    """The run's checkpoint control, after checking the options (one line, exit 2)."""
    from .checkpoint import Checkpointer, Every

    try:
        when = Every.parse(every)
    except ValueError as err:
        fail(str(err))
    if resume and folder is None:
        fail("--resume: needs --checkpoint DIR (the folder of the checkpoint to continue)")
    if folder is not None and folder.exists() and not folder.is_dir():
        fail(f"--checkpoint = '{folder}': not a folder")
    ck = Checkpointer(folder, cfg.to_toml(), method, when, resume)
    if ck.exists() and not resume:
        fail(f"checkpoint error: {ck.path} exists; pass --resume to continue it, or remove it")
    if resume and not ck.exists():
        typer.echo(f"note: no checkpoint {ck.path}; starting from the beginning", err=True)
    return ck


def _solve_guarded(cfg, method: str, ck, allow_loss: bool, **options):
    """:func:`gearpi.api.solve` (which applies the guards) under the checkpoint control and
    the signal handlers. Prints each warning as it comes and how a stationary run ended; an
    error ends in one line with the exit code of its kind (2 bad input, 3 refused by a guard,
    1 failed, 130/143 interrupted)."""
    import warnings

    from .api import solve
    from .checkpoint import CheckpointError, CheckpointRefused, Interrupted
    from .guards import GuardError
    from .stationary import StationaryWarning

    def log(line):
        typer.echo(line, err=True)

    try:
        with ck.signals(), warnings.catch_warnings():
            warnings.simplefilter("ignore", StationaryWarning)  # printed below, one line
            ds = solve(cfg, method, checkpoint=ck, allow_loss=allow_loss, log=log, **options)
    except ConfigError as err:  # input refused where it is resolved: an axis given in part
        fail(str(err))          # whose defaults do not fit it, PI's contact_loss, ...
    except CheckpointRefused as err:
        fail(str(err))
    except CheckpointError as err:
        fail(str(err), 1)
    except GuardError as err:
        kept = f" (checkpoint kept in {ck.path})" if ck.exists() else ""
        fail(f"{err}{kept}", 3)
    except Interrupted as err:
        fail(str(err), err.exit_code)
    except Exception as err:  # a bug, not the user's input: still one line, not a traceback
        if os.environ.get("GEARPI_TRACEBACK"):
            raise
        fail(f"internal error: {type(err).__name__}: {err} (a gearpi bug: please report it; "
             "GEARPI_TRACEBACK=1 shows the traceback)", 1)
    stationary = ds.attrs.get("stationary_message")
    if stationary is not None:  # [time] end = "stationary": how it ended
        if ds.attrs.get("stationary_converged"):
            if options.get("progress", True):
                typer.echo(stationary)
        else:
            typer.echo(stationary, err=True)
    return ds


@app.command()
def compare(
    a: Annotated[Path, typer.Argument(help="First result file.")],
    b: Annotated[Path, typer.Argument(help="Second result file.")],
):
    """Distances (L1, Hellinger) between the marginals of two results, per time."""
    from .io import read_result

    try:
        ds_a, ds_b = read_result(a), read_result(b)
    except ResultError as err:
        fail(str(err))
    try:
        from .analysis import compare_results
    except ImportError:
        fail("compare is not available yet")
    try:
        table = compare_results(ds_a, ds_b)
    except ResultError as err:
        fail(str(err))
    typer.echo(table)


@app.command()
def basins(
    config: ConfigArg,
    json_: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
    plot_dir: Annotated[
        Path | None, typer.Option(help="Write the phase portrait and basin figures here.")
    ] = None,
    n1: Annotated[int, typer.Option(min=2, help="Initial conditions along x1.")] = 61,
    n2: Annotated[int, typer.Option(min=2, help="Initial conditions along x2.")] = 41,
    span: Annotated[
        float, typer.Option(min=0.1, help="Grid half-width in initial-PDF standard deviations.")
    ] = 4.0,
    set_: SetOpt = None,
):
    """Deterministic attractors (Poincare section at the mesh period) and the fraction of the
    initial PDF in each basin of attraction (n1 x n2 initial conditions, each cell weighted by
    its exact Gaussian mass)."""
    import json

    from .deterministic import compute_basins, format_report

    cfg = _config(config, set_)
    result = compute_basins(cfg.gear(), cfg.initial.mean, cfg.initial.std, n1=n1, n2=n2,
                            span=span)
    report = result.report()
    if plot_dir is not None:
        from .plot import fig02a_attractors, fig02b_basins, save

        figures = [save(fig02a_attractors(result)[0], plot_dir / "fig02a_attractors.png"),
                   save(fig02b_basins(result)[0], plot_dir / "fig02b_basins.png")]
        report["figures"] = [str(f) for f in figures]
    if json_:
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(format_report(report))
    for f in report.get("figures", []):
        typer.echo(f"wrote {f}")


def _input_units() -> str:
    from .model.physical import INPUT_UNITS

    return "; ".join(f"{k} {u}" for k, u in INPUT_UNITS.items() if u not in ("1", "-"))


@app.command(help="The equivalent mass, scales and dimensionless numbers derived from the "
             "\\[physical] gear data (paper Appendix, eqs. A5-A11; docs/physical.md).\n\n"
             f"Input in SI units: {_input_units()}; damping_ratio and stiffness_variation "
             "dimensionless. Values that look like a unit mistake (a diameter in mm, say) give "
             "a one-line warning.")
def physical(config: ConfigArg, set_: SetOpt = None):
    """The derived values of a ``[physical]`` gear (the help text is built from
    ``gearpi.model.physical.INPUT_UNITS``)."""
    from .model.physical import describe

    cfg = _config(config, set_)
    if cfg.physical is None:
        fail(f"config error: {config}: no [physical] section; allowed: a config with one "
             "(see examples/physical_gear.toml)")
    typer.echo(describe(cfg.physical.build(), cfg.model.excitation))


@app.command()
def sweep(
    config: ConfigArg,
    output: Annotated[Path, typer.Option(
        "--output", "-o", help="Sweep NetCDF file; finished points are cached in OUT.points/.")],
    param: Annotated[list[str] | None, typer.Option(
        "--param", help="Swept key: section.key=start:stop:n (repeatable; all combinations).")]
    = None,
    method: Annotated[str, typer.Option(help="pi (path integration) or mcs (Monte Carlo).")]
    = "pi",
    workers: Annotated[int | None, typer.Option(
        help="Local dask cluster of N single-threaded workers (default: the cores).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="Address of an existing dask scheduler instead.")] = None,
    set_: SetOpt = None,
    quiet: QuietOpt = False,
    allow_loss: Annotated[bool, typer.Option(
        help="Accept a point that lost more than 1e-2 of the probability through a face "
        "(a warning instead of a refusal).")] = False,
):
    """Run every point of a parameter sweep on dask and stack the marginals and reliability
    measures into one file; a rerun computes only the missing points. A point refused by a
    guard, failed or warned on is listed with its message (exit 1 when any has no result)."""
    from .api import METHODS
    from .sweep import load_base, parse_param, run_sweep

    if method not in METHODS:
        fail(f"--method = {method!r}: allowed: {', '.join(METHODS)}")
    if workers is not None and workers < 1:
        fail(f"--workers = {workers}: allowed: an integer >= 1")
    try:
        params = [parse_param(p) for p in param or ()]
        report = run_sweep(load_base(config, set_ or ()), params, output, method=method,
                           workers=workers, scheduler=scheduler, progress=not quiet,
                           allow_loss=allow_loss)
    except ConfigError as err:
        fail(str(err))
    typer.echo(f"{report.summary()}; wrote {output}")
    for label, message in report.warned.items():
        typer.echo(f"warning: {label}: {message}", err=True)
    for label, message in report.failed.items():
        typer.echo(f"{report.status.get(label, 'failed')}: {label}: {message}", err=True)
    if report.failed:
        raise typer.Exit(1)


@app.command()
def plot(
    result: Annotated[Path, typer.Argument(help="A gearpi result file.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="PNG file to write.")],
    units: Annotated[str, typer.Option(
        help="model (dimensionless) or physical (µm, mm/s, ms, N m; needs a \\[physical] "
        "section), whatever the units of the file.")] = "model",
    index: Annotated[int, typer.Option(help="Save-time index (-1: the last).")] = -1,
):
    """Plot a result: the marginal PDF of every state and the joint PDF of (x1, x2) at one save
    time, in model units or in physical units (needs a \\[physical] config)."""
    from .io import read_result
    from .plot import fig_result, save
    from .units import UnitsError

    if units not in ("model", "physical"):
        fail(f"--units = {units!r}: allowed: model, physical")
    try:
        ds = read_result(result)
    except ResultError as err:
        fail(str(err))
    n_time = ds.sizes["time"]
    if not -n_time <= index < n_time:
        fail(f"--index = {index}: the result has {n_time} save times (allowed: "
             f"{-n_time} to {n_time - 1})")
    try:
        fig, _ = fig_result(ds, index=index, units=units)
    except UnitsError as err:
        fail(str(err))
    typer.echo(f"wrote {save(fig, output)}")
    if "survival" in ds:  # [first_passage] (issue 18): survival and hazard, a second file
        from .plot_first_passage import fig_first_passage

        fp_out = output.with_name(f"{output.stem}_survival{output.suffix or '.png'}")
        typer.echo(f"wrote {save(fig_first_passage(ds)[0], fp_out)}")


@app.command()
def paper(
    quick: Annotated[bool, typer.Option(
        help="Cases A and B only (Figs. 2-5, 8, 9, 12, 16), at gearpi's defaults against "
             "4e5 MCS paths (minutes).")] = False,
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder.")] = Path("out"),
    only: Annotated[str | None, typer.Option(
        help="Comma-separated paper figure numbers (2-19) to make, e.g. 4,8,13.")] = None,
):
    """The paper's figures (figNN_*.png; the full set: every one), the results behind them
    (cached by config hash in OUT/results, reused when rerun) and OUT/report.html with the PI
    vs MCS distances."""
    from .paper import FULL, QUICK, run_paper
    from .paper.catalogue import figure

    numbers = None
    if only is not None:
        try:
            numbers = [figure(int(x)).number for x in only.split(",") if x.strip()]
        except ValueError as err:
            fail(f"--only = {only!r}: {err}" if "allowed" in str(err) else
                 f"--only = {only!r}: allowed: comma-separated figure numbers 2-19")
    if output.exists() and not output.is_dir():
        fail(f"--output = '{output}': not a folder")
    summary = run_paper(output, QUICK if quick else FULL, only=numbers,
                        log=lambda line: typer.echo(line, err=True))
    typer.echo(f"report: {summary.report}")
    if summary.failed:
        typer.echo(f"{len(summary.failed)} failures: {summary.failed[0]} ...", err=True)
        raise typer.Exit(1)


def entry():
    """Console entry point: like ``app()``, but a usage error (unknown option, bad value) is
    ONE line on stderr with exit code 2, like every other input error."""
    try:  # typer >= 0.2x vendors click
        from typer._click.exceptions import ClickException, NoArgsIsHelpError
    except ImportError:  # pragma: no cover
        from click.exceptions import ClickException, NoArgsIsHelpError

    try:
        code = app(standalone_mode=False)
    except NoArgsIsHelpError as err:
        typer.echo(err.ctx.get_help() if err.ctx else str(err))
        code = 0
    except ClickException as err:
        ctx = getattr(err, "ctx", None)
        where = f"gearpi {ctx.info_name}" if ctx is not None and ctx.parent else "gearpi"
        typer.echo(f"error: {err.format_message()} (see '{where} --help')", err=True)
        code = 2
    except typer.Abort:
        typer.echo("interrupted", err=True)
        code = 130
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    entry()
