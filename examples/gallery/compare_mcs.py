"""PI against Monte Carlo on the same grid: marginals and their L1 distance.

Case A with filter F2 at 3 mesh periods on a coarse grid; ``gearpi.analysis.compare_rows``
gives the L1 distance and the part of it MCS sampling noise explains (what
``gearpi compare`` prints). Writes ``compare_mcs.png``.
"""

import sys
from pathlib import Path

from matplotlib.figure import Figure

from gearpi.analysis import compare_rows
from gearpi.api import solve
from gearpi.config import load_config
from gearpi.plot import marginal_panel, save

ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "gallery" / "img"

cfg = load_config(ROOT / "examples" / "paper.toml", [
    'noise.preset="F2"', "time.end=3", "grid.x1.n=81", "grid.x2.n=61", "grid.x3.n=21",
    "pi.dt=0.02", "mcs.n_samples=20000", 'mcs.scheme="rkm"'])
pi, mcs = solve(cfg, "pi", progress=False), solve(cfg, "mcs", progress=False)
rows = {r["pdf"]: r for r in compare_rows(pi, mcs)}
fig = Figure(figsize=(10.8, 3.2), layout="constrained")
axes = fig.subplots(1, 3, squeeze=False)
for ax, var in zip(axes[0], ("x1", "x2", "x3"), strict=True):
    r = rows[var]
    marginal_panel(var, 3, pi, mcs, ax=ax,
                   annotation=f"L1 = {r['l1']:.3f}\nfrom MCS noise: {r['noise_l1']:.3f}")
    print(f"{var}: L1 {r['l1']:.4f}, sampling noise {r['noise_l1']:.4f}")
fig.suptitle("case A, F2, t = 3 $t_p$: PI (line) vs MCS (markers)")
print("wrote", save(fig, out / "compare_mcs.png", dpi=110))
