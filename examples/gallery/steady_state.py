"""Run to the periodic steady state: ``[time] end = "stationary"`` (PI, linear model).

The linear gear (no backlash) with constant stiffness and no harmonic load relaxes to a
stationary Gaussian; gearpi stops when the joint PDF, sampled once per mesh period, changes
by less than ``tol`` (L1). The figure shows that change per period and the final marginal of
x1 against the exact Gaussian solution of the linear model at the same time.
Writes ``steady_state.png``.
"""

import sys
from pathlib import Path

from matplotlib.figure import Figure

from gearpi.api import solve
from gearpi.config import load_config
from gearpi.exact import solve_exact
from gearpi.plot import save

ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "gallery" / "img"

linear = ["model.backlash.enabled=false", 'model.stiffness.kind="constant"', "model.F_ah=0",
          "grid.x1.n=41", "grid.x2.n=31", "grid.x3.n=15", "pi.dt=0.02"]
cfg = load_config(ROOT / "examples" / "paper.toml",
                  [*linear, 'time.end="stationary"', "time.tol=1e-3"])
ds = solve(cfg, "pi", progress=False)
print(ds.attrs["stationary_message"])
n = int(ds.attrs["stationary_periods"])
exact = solve_exact(load_config(ROOT / "examples" / "paper.toml", [*linear, f"time.end={n}"]))
fig = Figure(figsize=(8.4, 3.2), layout="constrained")
axes = fig.subplots(1, 2, squeeze=False)
ax = axes[0, 0]
ax.semilogy(ds.period, ds.stationary_change, "o-", ms=3)
ax.axhline(ds.attrs["stationary_tol"], color="0.4", ls="--", label="tol")
ax.set_xlabel("mesh period n")
ax.set_ylabel(r"$\int\!\!\int |p_n - p_{n-1}|$")
ax.legend()
ax = axes[0, 1]
ax.plot(ds.x1, ds.pdf_x1.values[-1], label="PI, stationary")
ax.plot(exact.x1, exact.pdf_x1.values[-1], "k:", label=f"exact at {n} $t_p$")
ax.set_xlabel("$x_1 = q$")
ax.set_ylabel("$p(x_1)$")
ax.legend(fontsize=8)
fig.suptitle(f"linear gear: stationary after {n} mesh periods")
print("wrote", save(fig, out / "steady_state.png", dpi=110))
