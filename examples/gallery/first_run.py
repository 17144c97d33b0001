"""A first run: the response PDF of the paper's gear pair after 3 mesh periods, by PI.

Small settings (a coarse grid, 3 periods) so it runs in seconds; drop the ``--set``-style
overrides for gearpi's defaults. Writes ``first_run.png`` into the folder given as the
first argument (default: the documentation's gallery images).
"""

import sys
from pathlib import Path

from gearpi.api import solve
from gearpi.config import load_config
from gearpi.plot import fig_result, save

ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "gallery" / "img"

cfg = load_config(ROOT / "examples" / "paper.toml",
                  ["time.end=3", "grid.x1.n=61", "grid.x2.n=45", "grid.x3.n=15", "pi.dt=0.02"])
ds = solve(cfg, "pi", progress=False)  # an xarray.Dataset: PDFs, mass, reliability measures
print(f"P(contact loss) at 3 t_p: {float(ds.p_contact_loss[-1]):.3f}")
fig, _ = fig_result(ds)
print("wrote", save(fig, out / "first_run.png", dpi=110))
