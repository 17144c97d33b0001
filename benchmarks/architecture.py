"""Architecture figures of issue 16: the walk of the config through one PI run, and the
longest function and largest class.

    python benchmarks/architecture.py walk [--config-only] [ARGS...]
        # traces `gearpi run examples/paper.toml --method pi` (ARGS: extra --set ...)
    python benchmarks/architecture.py sizes            # longest function, largest class (ast)

``walk`` traces every call into a gearpi source file (``sys.settrace``) that receives the run's
``Config`` among its arguments (directly, or as ``self.cfg``), or its ``Problem`` (directly, or
as ``self.problem``), and reports the files entered, the calls that climb back up the layers
(the callee in a higher layer than the caller, by :data:`LAYERS`, the order of the
import-linter contract in pyproject.toml) and the returns to a file already left (in the
sequence of the files of those calls, consecutive calls in one file counted once). With
``--config-only`` it counts the calls carrying the ``Config`` alone (what issue 16 asks: the
engines never see it).
"""

from __future__ import annotations

import ast
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "gearpi"

#: bottom to top, as the layers contract of pyproject.toml (module prefixes after "gearpi.")
LAYERS = [
    ["tolerances"],
    ["model"],
    ["defaults"],
    ["config", "deterministic"],
    ["grid", "schedule", "problem", "options"],
    ["checkpoint", "cluster", "io", "analysis", "reliability"],
    ["guards", "stationary"],
    ["pi", "mcs", "exact"],
    ["api"],
    ["units"],
    ["plot"],
    ["sweep"],
    ["paper", "plot_sweep"],
    ["cli", "__main__"],
]
#: the target layering of issue 16 (config, the TOML schema, at the io layer above the
#: methods): the walk counts its climbs with both orders
LAYERS_ISSUE = [
    ["tolerances"],
    ["model", "deterministic"],
    ["grid", "schedule", "problem", "options", "defaults"],
    ["checkpoint", "cluster", "guards", "stationary", "pi", "mcs", "exact", "methods", "api"],
    ["analysis", "reliability"],
    ["config", "io", "units"],
    ["plot"],
    ["sweep", "paper", "plot_sweep"],
    ["cli", "__main__"],
]


def _module(path: str) -> str | None:
    p = Path(path)
    try:
        rel = p.resolve().relative_to(SRC.resolve())
    except ValueError:
        return None
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str, layers=LAYERS) -> int:
    for rank, names in enumerate(layers):
        for name in names:
            if module == name or module.startswith(name + "."):
                return rank
    return -1


def walk(extra: list[str]) -> None:
    from gearpi.cli import app
    from gearpi.config import Config

    carriers: tuple[type, ...] = (Config,)
    config_only = "--config-only" in extra
    extra = [a for a in extra if a != "--config-only"]
    try:
        from gearpi.problem import Problem  # after issue 16

        if not config_only:
            carriers = (Config, Problem)
    except ImportError:
        pass

    calls: list[tuple[str, str, str]] = []  # (caller module, callee module, function)

    def carries(frame) -> bool:
        code = frame.f_code
        for name in code.co_varnames[: code.co_argcount + code.co_kwonlyargcount]:
            v = frame.f_locals.get(name)
            if isinstance(v, carriers):
                return True
            if name == "self" and any(isinstance(getattr(v, attr, None), carriers)
                                      for attr in ("cfg", "problem")):
                return True
        return False

    def tracer(frame, event, arg):
        if event != "call":
            return None
        callee = _module(frame.f_code.co_filename)
        if callee is None:
            return None
        if carries(frame):
            back = frame.f_back
            while back is not None and _module(back.f_code.co_filename) is None:
                back = back.f_back
            caller = _module(back.f_code.co_filename) if back is not None else "<entry>"
            calls.append((caller, callee, frame.f_code.co_name))
        return None

    with tempfile.TemporaryDirectory() as tmp:
        args = ["run", str(ROOT / "examples" / "paper.toml"), "--method", "pi", "-q",
                "-o", str(Path(tmp) / "walk.nc"), *extra]
        sys.settrace(tracer)
        try:
            app(args, standalone_mode=False)
        finally:
            sys.settrace(None)
    files = []
    for _, callee, _ in calls:
        if callee not in files:
            files.append(callee)
    seq = []
    for _, callee, _ in calls:
        if not seq or seq[-1] != callee:
            seq.append(callee)
    seen, returns = set(), 0
    for i, m in enumerate(seq):
        if m in seen:
            returns += 1
        if i:
            seen.add(seq[i - 1])
    print(f"calls carrying the config: {len(calls)}")
    print(f"files entered: {len(files)}: {', '.join(files)}")
    for title, layers in (("the contract's layers", LAYERS), ("issue 16's layers",
                                                                  LAYERS_ISSUE)):
        climbs = [(a, b, f) for a, b, f in calls
                  if a != b and _layer(b, layers) > _layer(a, layers) >= 0]
        print(f"climbs back up {title}: {len(climbs)}")
        for a, b, f in climbs:
            print(f"    {a} (layer {_layer(a, layers)}) -> {b}.{f} (layer {_layer(b, layers)})")
    print(f"returns to a file already left: {returns}")


def sizes() -> None:
    funcs, classes = [], []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            n = node.end_lineno - node.lineno + 1 if hasattr(node, "end_lineno") else 0
            where = f"{path.relative_to(ROOT)}:{node.lineno if hasattr(node, 'lineno') else 0}"
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                funcs.append((n, node.name, where))
            elif isinstance(node, ast.ClassDef):
                classes.append((n, node.name, where))
    for title, rows in (("longest functions", funcs), ("largest classes", classes)):
        print(title + ":")
        for n, name, where in sorted(rows, reverse=True)[:5]:
            print(f"    {n:4d} lines  {name}  ({where})")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "sizes":
        sizes()
    elif len(sys.argv) > 1 and sys.argv[1] == "walk":
        walk(sys.argv[2:])
    else:
        print(__doc__)
        sys.exit(2)
