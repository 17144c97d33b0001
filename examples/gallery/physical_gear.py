"""A gear pair given in SI units (examples/physical_gear.toml): its PDF in micrometres.

gearpi derives the dimensionless numbers from the ``[physical]`` section (paper Appendix,
A1-A12), runs MCS (8000 paths, 2 mesh periods) and ``gearpi.units.to_physical`` shows the
result in um, mm/s, N m and ms. Writes ``physical_gear.png``.
"""

import sys
from pathlib import Path

from gearpi.api import solve
from gearpi.config import load_config
from gearpi.plot import fig_result, save
from gearpi.units import to_physical

ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "gallery" / "img"

cfg = load_config(ROOT / "examples" / "physical_gear.toml",
                  ["time.end=2", "mcs.n_samples=8000", 'mcs.scheme="rkm"',
                   "grid.x1.n=61", "grid.x2.n=45", "grid.x3.n=15"])
ds = to_physical(solve(cfg, "mcs", progress=False))
mean, std = float(ds.x1_mean[-1]), float(ds.x1_std[-1])
print(f"q at 2 t_p = {float(ds.time[-1]):.3g} ms: mean {mean:.1f} um, std {std:.1f} um")
fig, _ = fig_result(ds, units="physical")
print("wrote", save(fig, out / "physical_gear.png", dpi=110))
