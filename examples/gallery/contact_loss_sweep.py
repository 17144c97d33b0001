"""P(contact loss) over a sweep of the mesh frequency Omega_h (Monte Carlo, small settings).

Each point is an MCS run of 4000 paths to 3 mesh periods; ``gearpi.sweep.run_sweep`` stacks
their reliability measures along ``Omega_h`` (``workers=0``: in this process; the CLI
``gearpi sweep`` runs the points on dask). Writes ``contact_loss_sweep.png``.
"""

import sys
import tempfile
from pathlib import Path

from gearpi.io import read_result
from gearpi.plot import save
from gearpi.plot_sweep import stochastic_frequency_response
from gearpi.sweep import load_base, parse_param, run_sweep

ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "gallery" / "img"

base = load_base(ROOT / "examples" / "paper.toml",
                 ["time.end=3", "mcs.n_samples=4000", 'mcs.scheme="rkm"', "pi.dt=0.02"])
with tempfile.TemporaryDirectory() as tmp:
    run_sweep(base, [parse_param("model.Omega_h=0.4:1.4:11")], Path(tmp) / "sweep.nc",
              method="mcs", workers=0, progress=False)
    ds = read_result(Path(tmp) / "sweep.nc")
print("P(contact loss):", ds.p_contact_loss.isel(save=-1).round(3).values)
fig, _ = stochastic_frequency_response(ds)
print("wrote", save(fig, out / "contact_loss_sweep.png", dpi=110))
