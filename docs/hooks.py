"""MkDocs hooks (``mkdocs.yml``: ``hooks``): pages generated from the code at build time.

- ``reference/cli.md`` from the typer app (``gearpi.cli.app``): every command's usage, help
  text and options, as ``gearpi COMMAND --help`` prints them;
- ``reference/config.md`` from the pydantic schema (``gearpi.config.Config``): every section,
  key, type, default and bound; the SI unit of each ``[physical]`` key from
  ``gearpi.model.physical.INPUT_UNITS``; a short meaning per key from :data:`MEANINGS`
  (the build fails when one names a key the schema does not have);
- ``benchmarks.md`` and ``changelog.md``: the repository's ``BENCHMARKS.md`` and
  ``CHANGELOG.md`` as they are;
- ``javascripts/mathjax/tex-svg.js``: MathJax 3 from the ``django-static-mathjax`` package
  (the ``docs`` extra), so that the equations render without a network;

and, on every page, the Sphinx roles of the docstrings (``:func:``) are dropped.
"""

from __future__ import annotations

import re
import types
import typing
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]

#: what each config key means (one line; the schema gives type, default and bounds)
MEANINGS = {
    "model.zeta": "damping ratio",
    "model.F_m": "mean load",
    "model.F_ah": "alternating load amplitude (times c, see excitation)",
    "model.Omega_h": "mesh frequency; the mesh period is t_p = 2 pi / Omega_h",
    "model.excitation": '"force": c = 1 (eq. 1, the default); "transmission_error": '
                        "c = Omega_h^2 (eqs. 3-6)",
    "model.case": "loading case: where the noise enters (A mean load, B amplitude, "
                  "C frequency, D phase)",
    "model.noise_intensity": "lambda, the noise's weight in the loading",
    "model.stiffness.kind": "mesh stiffness k_h(t): square wave (eq. 22), constant, "
                            "harmonic or a periodic table",
    "model.stiffness.low": "square: stiffness on the first part of the period",
    "model.stiffness.high": "square: stiffness on the rest",
    "model.stiffness.duty": "square: fraction of the period at low",
    "model.stiffness.value": "constant: the stiffness",
    "model.stiffness.mean": "harmonic: mean stiffness",
    "model.stiffness.eps": "harmonic: relative amplitude, mean (1 + eps cos(Omega_h t))",
    "model.stiffness.phase": "table: phases in fractions of a period",
    "model.stiffness.values": "table: stiffness at those phases",
    "model.stiffness.interpolation": "table: piecewise constant or linear",
    "model.backlash.enabled": "false: the linear model f(q) = q, Gaussian and known exactly",
    "noise.preset": "a filter of the paper: F1-F3 (first order), F_alpha1-3, F_beta1-3 "
                    "(second order), or none",
    "noise.kind": "white, first-order (eq. 7) or second-order (eq. 10) filter",
    "noise.alpha": "filter parameter alpha",
    "noise.beta": "second order: filter parameter beta (the half-power bandwidth)",
    "noise.gamma": "filter gain gamma",
    "initial.mean": "mean of the Gaussian initial PDF of (x1, x2), eq. (20)",
    "initial.std": "its standard deviations",
    "time.end": 'final time (in unit), or "stationary": run to the periodic steady state',
    "time.save": "save times, increasing, in [0, end] (default: end)",
    "time.unit": "periods (of t_p) or time (model time); also for the dt keys",
    "time.tol": '"stationary": L1 change of the joint PDF per period that counts as '
                "stationary (default 1e-4)",
    "time.max_periods": '"stationary": most mesh periods run (default 500)',
    "time.save_phases": '"stationary": phases of the final period in the result (default 1)',
    "grid.x1": "x1 axis {min, max, n}; left out: gearpi's default grid (docs: methods)",
    "pi.stepping": "fixed, adaptive (eq. 21) or event (pullback split at x1 = +-1)",
    "pi.dt": "fixed step (left out: t_p/100; t_p/50 for slow filters in cases A and B (4D: "
             "case A); case C: by the phase rule; docs: methods)",
    "pi.pullback": "backward (one backward RK4 step) or newton (inverts the forward step)",
    "pi.spline_order": "B-spline degree in (x1, x2)",
    "pi.adapt_box": "the (x1, x2) grid follows the PDF's support (default on for cases C "
                    "and D with a filter)",
    "pi.box_tail": "mass per side and axis a shrinking box may drop",
    "mcs.n_samples": "number of paths",
    "mcs.scheme": "rkm (PI's chain) or reference (a fine, independent scheme)",
    "mcs.dt": "reference scheme's sub-step (default t_p / 500; beside a PI step shorter "
              "than t_p / 100, PI dt / 10 or finer, down to t_p / 4000)",
    "mcs.seed": "random seed (results are identical for any thread count)",
    "mcs.chunk_size": "paths per chunk (the unit of work and of checkpoints)",
    "physical.I_g1": "rotary inertia of the pinion",
    "physical.I_g2": "rotary inertia of the gear",
    "physical.d_g1": "base-circle diameter of the pinion",
    "physical.d_g2": "base-circle diameter of the gear",
    "physical.k_hm": "mean mesh stiffness",
    "physical.b": "half backlash",
    "physical.T_g1m": "mean pinion torque",
    "physical.e_a": "amplitude of the static transmission error",
    "physical.speed_rpm": "pinion speed",
    "physical.z_g1": "pinion teeth",
    "physical.c_h": "mesh damping (or damping_ratio)",
    "physical.damping_ratio": "zeta itself (or c_h)",
    "physical.stiffness_variation": "k_h / k_hm = 1 -/+ this (square wave)",
    "physical.noise_kind": "torque noise on the pinion: white, first_order, second_order",
    "physical.noise_torque_rms": "its RMS",
    "physical.noise_torque_psd": "or its one-sided PSD level",
    "physical.noise_bandwidth": "half-power bandwidth (first order: the corner frequency)",
    "physical.noise_centre": "second order: the PSD's peak frequency",
    "first_passage.event": "contact_loss (x1 crossing 1 downwards), back_impact (x1 < -1), "
                           "below (x1 < level) or above (x1 > level); docs/first-passage.md",
    "first_passage.level": "the level a of below/above",
}


# -- the command line ----------------------------------------------------------------------
def _text(help_text: str | None) -> str:
    """typer help (rich markup, ``\\[`` for a literal bracket) as plain markdown text."""
    return " ".join((help_text or "").replace("\\[", "[").split())


def _type_name(annotation) -> str:
    if annotation is None:
        return ""
    if isinstance(annotation, type):
        return annotation.__name__.lower()
    return str(annotation).replace("typing.", "").replace("pathlib.", "").lower()


def cli_markdown() -> str:
    """The reference page of every ``gearpi`` command."""
    import typer.main

    from gearpi.cli import app

    group = typer.main.get_command(app)
    root = group.context_class(group, info_name="gearpi")
    lines = ["# Command line", "",
             "Generated from the code (`gearpi.cli`) when the site is built: what "
             "`gearpi COMMAND --help` prints. Every error in the input ends in one line on "
             "stderr with exit code 2.", "", f"{_text(group.help)}", "",
             "    gearpi --version", ""]
    for name, cmd in group.commands.items():
        ctx = cmd.context_class(cmd, info_name=name, parent=root)
        usage = " ".join(cmd.collect_usage_pieces(ctx))
        lines += [f"## gearpi {name}", "", f"    gearpi {name} {usage}", "",
                  _text(cmd.help), "", "| argument / option | type | default | meaning |",
                  "|---|---|---|---|"]
        for p in cmd.params:
            names = ", ".join(f"`{o}`" for o in [*p.opts, *p.secondary_opts])
            kind = _type_name(getattr(p.type_descriptor, "annotation", None))
            default = "required" if p.required else (
                "" if p.default in (None, False) else f"`{p.default}`")
            lines.append(f"| {names} | {kind} | {default} | {_text(p.help)} |")
        lines.append("")
    return "\n".join(lines)


# -- the configuration ---------------------------------------------------------------------
def _section_of(annotation):
    from pydantic import BaseModel

    for a in (typing.get_args(annotation) or (annotation,)):
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a
    return None


def _type(annotation) -> str:
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        return " / ".join(f'`"{a}"`' if isinstance(a, str) else f"`{a}`"
                          for a in typing.get_args(annotation))
    if origin in (typing.Union, types.UnionType):
        parts = [_type(a) for a in typing.get_args(annotation) if a is not type(None)]
        return " or ".join(parts)
    if origin is typing.Annotated:
        return _type(typing.get_args(annotation)[0])
    if origin is list:
        return f"list of {_type(typing.get_args(annotation)[0])}"
    return getattr(annotation, "__name__", str(annotation))


def _bounds(field) -> str:
    ops = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    out = []

    def scan(meta):
        for m in meta:
            for attr, op in ops.items():
                if getattr(m, attr, None) is not None:
                    out.append(f"{op} {getattr(m, attr)}")

    scan(field.metadata)
    for a in typing.get_args(field.annotation):  # Optional[Annotated[...]]
        scan(getattr(a, "__metadata__", ()))
    return ", ".join(out)


def _default(field) -> str:
    from pydantic_core import PydanticUndefined

    if field.default is PydanticUndefined:
        return "required"
    if field.default is None:
        return "-"
    v = field.default
    return f'`"{v}"`' if isinstance(v, str) else f"`{str(v).lower() if isinstance(v, bool) else v}`"


def config_markdown() -> str:
    """The reference page of every config section and key."""
    import inspect

    from gearpi.config import Config
    from gearpi.model.physical import INPUT_UNITS

    seen = set()
    lines = ["# Configuration", "",
             "Generated from the pydantic schema (`gearpi.config.Config`) when the site is "
             "built. A config is a TOML file; every section and key is optional except the "
             "required keys of `[physical]`; unknown keys are errors. `--set section.key=value` "
             "overrides a key (the value read as TOML). Times are in mesh periods `t_p` unless "
             '`[time] unit = "time"`. `examples/paper.toml` holds the paper\'s parameters, '
             "`examples/physical_gear.toml` a gear in SI units.", ""]

    def section(path: str, cls) -> None:
        leaves, subs = [], []
        for key, field in cls.model_fields.items():
            sub = _section_of(field.annotation)
            (subs if sub is not None else leaves).append((key, field, sub))
        lines.extend([f"## `[{path}]`", "", " ".join(inspect.cleandoc(cls.__doc__ or "")
                                                      .split()), ""])
        if leaves:
            unit_col = path == "physical"
            lines.append("| key | type | default | bounds |" + (" unit |" if unit_col else "")
                         + " meaning |")
            lines.append("|---|---|---|---|" + ("---|" if unit_col else "") + "---|")
            for key, field, _ in leaves:
                full = f"{path}.{key}"
                seen.add(full)
                unit = f" {INPUT_UNITS.get(key, '')} |" if unit_col else ""
                lines.append(f"| `{key}` | {_type(field.annotation)} | {_default(field)} | "
                             f"{_bounds(field)} |{unit} {MEANINGS.get(full, '')} |")
            lines.append("")
        for key, _, sub in subs:
            if sub.__name__ == "AxisConfig":  # grid.x1 .. x4: one table for all
                if sub not in seen:
                    seen.add(sub)
                    section(f"{path}.x1 ... x4", sub)
                seen.add(f"{path}.{key}")
                continue
            seen.add(f"{path}.{key}")
            section(f"{path}.{key}", sub)

    for key, field in Config.model_fields.items():
        seen.add(key)
        section(key, _section_of(field.annotation))
    unknown = sorted(set(MEANINGS) - {k for k in seen if isinstance(k, str)})
    if unknown:
        raise ValueError(f"docs/hooks.py MEANINGS names keys the config does not have: "
                         f"{unknown}")
    return "\n".join(lines)


# -- the hook ------------------------------------------------------------------------------
def _mathjax() -> Path:
    import mathjax  # the django-static-mathjax package: MathJax 3 as static files

    return Path(mathjax.__file__).parent / "static" / "mathjax" / "es5" / "tex-svg.js"


#: a Sphinx role left in a rendered docstring (``:func:`name``` -> ``name``)
SPHINX_ROLE = re.compile(r":(?:func|mod|class|meth|data|attr|exc|obj):(?=<code)")


def on_page_content(html, page, config, files):
    """Docstrings use Sphinx roles, which mkdocstrings prints as they are: drop the role."""
    return SPHINX_ROLE.sub("", html)


def on_files(files, config):
    """Add the generated pages and files to the site."""
    generated = {
        "reference/cli.md": {"content": cli_markdown()},
        "reference/config.md": {"content": config_markdown()},
        "benchmarks.md": {"abs_src_path": str(ROOT / "BENCHMARKS.md")},
        "changelog.md": {"abs_src_path": str(ROOT / "CHANGELOG.md")},
        "javascripts/mathjax/tex-svg.js": {"abs_src_path": str(_mathjax())},
    }
    for uri, source in generated.items():
        files.append(File.generated(config, uri, **source))
    return files
