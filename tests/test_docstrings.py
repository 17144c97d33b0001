"""Public functions carry numpydoc sections (issue 16): checked by ``numpydoc.validate``.

Only the codes in ``CODES`` are enforced; numpydoc's style codes (summary line length,
See Also, Examples, ...) are not.
"""

from __future__ import annotations

import importlib
import inspect

import pytest
import typer
from numpydoc.validate import validate  # the dev extra: a missing numpydoc must not pass

#: modules whose public functions (and the public methods and properties of their public
#: classes) are checked: every module of the package that defines functions. The typer
#: commands of gearpi.cli are not checked (:func:`_typer_commands`).
MODULES = (
    "gearpi.analysis",
    "gearpi.checkpoint",
    "gearpi.cluster",
    "gearpi.config",
    "gearpi.deterministic",
    "gearpi.errors",
    "gearpi.grid",
    "gearpi.io",
    "gearpi.schedule",
    "gearpi.stationary",
    "gearpi.sweep",
    "gearpi.units",
    "gearpi.model.gear",
    "gearpi.model.noise",
    "gearpi.model.physical",
    "gearpi.model.presets",
    "gearpi.model.trig",
    "gearpi.plot",
    "gearpi.plot_first_passage",
    "gearpi.plot_sweep",
    "gearpi.paper.cache",
    "gearpi.paper.catalogue",
    "gearpi.paper.figures",
    "gearpi.paper.report",
    "gearpi.paper.runner",
    "gearpi.api",
    "gearpi.problem",
    "gearpi.options",
    "gearpi.defaults",
    "gearpi.guards",
    "gearpi.exact",
    "gearpi.model.sde",
    "gearpi.pi.active",
    "gearpi.pi.box",
    "gearpi.pi.checkpointing",
    "gearpi.pi.kernel",
    "gearpi.pi.kernel2d",
    "gearpi.pi.losses",
    "gearpi.pi.pullback",
    "gearpi.pi.result",
    "gearpi.pi.spline",
    "gearpi.pi.stepping",
    "gearpi.mcs.engine",
    "gearpi.mcs.kernels",
    "gearpi.mcs.solve",
    "gearpi.mcs.fp_kernels",
    "gearpi.pi.absorb",
    "gearpi.pi.solver",
    "gearpi.pi.stationary",
    "gearpi.reliability",
    "gearpi.cli",
    "gearpi.first_passage",
    "gearpi.mcs.stationary",
    "gearpi.mcs.step_bias",
)
#: GL08 no docstring; PR01 a parameter not documented, PR02 a documented parameter that does
#: not exist, PR03 parameters out of order, PR07 a parameter without description, PR10 no
#: space around the colon of ``name : type``; RT01 no Returns section for a function that
#: returns something, RT02 several names on one Returns line, RT03 a return value without
#: description; YD01 no Yields section for a generator
CODES = {"GL08", "PR01", "PR02", "PR03", "PR07", "PR10", "RT01", "RT02", "RT03", "YD01"}


def _defined_here(obj, module) -> bool:
    # numba's njit dispatchers carry the __module__ of the Python function they wrap, and
    # numpydoc reads their signature and docstring through it (``py_func``)
    return getattr(obj, "__module__", None) == module.__name__


def _typer_commands(module) -> set:
    """Ids of the functions of ``module`` that are commands (or the callback) of its typer apps.

    typer prints a command's whole docstring as its ``--help`` text, so numpydoc sections
    there would clutter the help; their parameters are documented by the ``help=`` of their
    ``typer.Option`` / ``typer.Argument`` instead, and these functions are not checked."""
    funcs = set()
    for obj in vars(module).values():
        if isinstance(obj, typer.Typer):
            funcs.update(id(c.callback) for c in obj.registered_commands)
            if obj.registered_callback is not None:
                funcs.add(id(obj.registered_callback.callback))
    return funcs


def public_names(module_name: str) -> list[str]:
    """The dotted names of the public functions, methods and properties of ``module_name``."""
    module = importlib.import_module(module_name)
    commands = _typer_commands(module)
    names = []
    for name, obj in vars(module).items():
        if name.startswith("_") or not _defined_here(obj, module) or id(obj) in commands:
            continue
        if inspect.isclass(obj):
            for meth, member in vars(obj).items():
                if meth.startswith("_"):
                    continue
                func = member.__func__ if isinstance(member, (classmethod, staticmethod)) \
                    else member
                # numpydoc checks a property's docstring only (GL08), not Returns
                if inspect.isfunction(func) or isinstance(func, property):
                    names.append(f"{module_name}.{name}.{meth}")
        elif callable(obj):
            names.append(f"{module_name}.{name}")
    return names


NAMES = [n for m in MODULES for n in public_names(m)]


@pytest.mark.parametrize("name", NAMES)
def test_numpydoc_sections(name):
    errors = [f"{code}: {msg}" for code, msg in validate(name)["errors"] if code in CODES]
    assert not errors, f"{name}: " + "; ".join(errors)


def test_the_check_finds_the_functions():
    assert "gearpi.model.gear.backlash" in NAMES  # an njit dispatcher
    assert "gearpi.analysis.l1_distance" in NAMES
    assert "gearpi.cli.fail" in NAMES
    assert "gearpi.cli.run" not in NAMES  # a typer command: its help is its docstring
