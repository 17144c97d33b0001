"""The active-set PI engine (issue 17, gearpi.pi.active) against the dense engine, the exact
Gaussian of the linear model and its own invariants (mass + losses, resume, threads)."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from conftest import PAPER_TOML, linear_cfg
from gearpi.config import load_config
from gearpi.pi import PIEngine, solve_pi
from gearpi.pi.active import TILE, dilate, geometry, prefilter_regions, prefilter_tiles
from gearpi.pi.spline import PAD_LO, band_factors, new_coefficients, prefilter_slices
from test_pi import LINEAR_GRID, l1_to_exact

#: grids of several tiles per axis (16 x 16 nodes a tile) that stay fast
GRID_3D = ("grid.x1={min=-2.5, max=3.5, n=121}", "grid.x2={min=-2.5, max=2.5, n=81}",
           "grid.x3={min=-5, max=5, n=15}")
GRID_4D = ("noise.preset='F_alpha2'", "grid.x1={min=-2.5, max=3.5, n=97}",
           "grid.x2={min=-2.5, max=2.5, n=65}", "grid.x3={min=-5, max=5, n=9}",
           "grid.x4={min=-5, max=5, n=9}")
WHITE = ("noise.preset='none'", "noise.kind='white'", "grid.x1={min=-2.5, max=3.5, n=161}",
         "grid.x2={min=-2.5, max=2.5, n=121}")
CASES = {"3D": GRID_3D, "3D-event": (*GRID_3D, "pi.stepping='event'"),
         "3D-adaptive": (*GRID_3D, "pi.stepping='adaptive'"),
         "3D-caseD-box": (*GRID_3D, "model.case='D'", "pi.adapt_box=true"),
         "4D": GRID_4D, "2D": WHITE,
         # sub-steps: the tile pullback shares the dense one's departure points
         # (gearpi.pi.pullback.departures), so it runs the same chain
         "3D-substeps": (*GRID_3D, "pi.substeps=2")}


def _pair(sets, thr):
    # the dense engine by name (case D's default is the active set: gearpi.defaults)
    dense = solve_pi(load_config(PAPER_TOML, [*sets, "pi.active_threshold=0.0"]),
                     progress=False)
    act = solve_pi(load_config(PAPER_TOML, [*sets, f"pi.active_threshold={thr!r}"]),
                   progress=False)
    return dense, act


def _l1(a, b, ax):
    """L1 (trapezoid on the saved grid) between two runs' marginals of ``ax``, per save."""
    x = a[ax].values
    return (x[1] - x[0]) * np.abs(a[f"pdf_{ax}"].values - b[f"pdf_{ax}"].values).sum(axis=1)


def test_threshold_zero_or_none_is_the_dense_engine_bitwise():
    sets = ["time.end=0.3", *GRID_3D]
    ref = solve_pi(load_config(PAPER_TOML, sets), progress=False)
    zero = solve_pi(load_config(PAPER_TOML, [*sets, "pi.active_threshold=0.0"]),
                    progress=False)
    assert set(ref.variables) == set(zero.variables)
    for name in ref.variables:
        assert ref[name].values.tobytes() == zero[name].values.tobytes(), name


@pytest.mark.parametrize("case", list(CASES))
def test_active_differs_from_dense_by_the_dropped_mass_only(case):
    """The PI step is a Markov operator up to the spline's ringing: a density differing by
    the dropped tiles (L1 = their mass) stays that close, so at every save the marginals'
    L1 distance to the dense run is at most the cumulative dropped mass, with 20 % for the
    ringing and the renormalisation, plus 1e-10 for the prefilter rectangles' halo
    (rho^halo ~ 1e-14 relative a step). A threshold large enough that something is dropped;
    the drop must also not be nil (the bound would be vacuous)."""
    sets = ["time.end=1.5", "time.save=[0.5, 1.0, 1.5]", *CASES[case]]
    dense, act = _pair(sets, 1e-6)
    dropped = np.cumsum(act["step_loss_dropped"].values)
    t_step = act["step_t"].values
    drop_at = np.interp(act.time.values, np.concatenate([[0.0], t_step]),
                        np.concatenate([[0.0], dropped]))
    assert dropped[-1] > 1e-9, dropped[-1]
    for ax in ("x1", "x2"):
        err = _l1(dense, act, ax)
        assert np.all(err <= 1.2 * drop_at + 1e-10), (ax, err, drop_at)
    n_total = np.prod(act.attrs["grid_shape"])
    assert act["step_active_nodes"].values.max() <= n_total


def test_mass_plus_all_losses_is_one_and_the_density_holds_that_mass():
    """The trapezoid mass of the engine's density after the run is the mass it reports,
    and that is 1 minus every booked loss, the dropped tiles included (to rounding: 1e-12
    over ~100 steps of sums of ~1)."""
    cfg = load_config(PAPER_TOML, ["time.end=1.0", *GRID_3D, "pi.active_threshold=1e-6"])
    eng = PIEngine(cfg)
    ds = eng.run(progress=False)
    lost = sum(float(ds[f"step_loss_{f}"].sum()) for f in eng.faces)
    assert float(ds["step_loss_dropped"].sum()) > 1e-7  # something was dropped
    assert abs(eng.red.mass(eng.p) - eng.history["mass"][-1]) < 1e-12
    assert abs(eng.history["mass"][-1] + lost - 1.0) < 1e-12
    # and p is exactly zero outside the active tiles
    m = np.repeat(np.repeat(eng.active.pm, TILE, 1), TILE, 2)[:, :eng.p.shape[1],
                                                                 :eng.p.shape[2]]
    assert not np.any(eng.p[~m])
    # the marginals the engine reuses (from the last clipping's tile sums, times the step's
    # scaling) are those of a pass over its density, to rounding (sums of ~1e4 terms of ~1)
    assert eng.active.sums_factor is not None
    m1, m2 = eng.active.marginals(eng)
    eng.active.sums_factor = None
    d1, d2 = eng.active.marginals(eng)
    j = eng.red.joint(eng.p)
    for got, ref in ((m1, d1), (m2, d2), (d1, j @ eng.red.w["x2"]), (d2, eng.red.w["x1"] @ j)):
        assert np.abs(got - ref).max() <= 1e-13 * np.abs(ref).max()


def test_linear_model_with_the_active_set_matches_the_exact_gaussian():
    """test_pi's issue-4 target (L1 <= 0.002 at 1, 5, 10 t_p, 121 x 81 x 31) with the active
    set on at 1e-8."""
    cfg = linear_cfg(*LINEAR_GRID, "time.save=[1.0, 5.0, 10.0]", "pi.active_threshold=1e-8")
    ds = solve_pi(cfg, progress=False)
    err = l1_to_exact(ds, cfg, ("x1", "x2"))
    assert err.max() <= 0.002, err
    assert ds["step_active_nodes"].values[-1] < np.prod(ds.attrs["grid_shape"])


def test_active_nodes_fall_where_the_density_concentrates():
    """Case A, fixed box: the damping contracts the initial spread onto the attractors, so
    the active set shrinks below the grid (on this coarse grid the two tiles of reach around
    the holding ones are much of it: measured 0.95 of the nodes at 4 t_p)."""
    cfg = load_config(PAPER_TOML, ["time.end=4.0", *GRID_3D, "pi.active_threshold=1e-7"])
    ds = solve_pi(cfg, progress=False)
    active = ds["step_active_nodes"].values
    assert active[0] == np.prod(ds.attrs["grid_shape"])  # the first step: every tile
    assert active[-1] < active[0]


@pytest.mark.parametrize("noise", [GRID_3D, GRID_4D, WHITE,
                                   (*WHITE, "pi.adapt_box=true",
                                    "grid.x1={min=-8, max=8, n=161}")],
                         ids=["3D", "4D", "2D", "2D-adaptive-box"])
def test_checkpoint_resume_is_bitwise(tmp_path, noise):
    """Stop at step 5 and resume: bit-identical to the uninterrupted run (the tile mask is
    part of the checkpoint)."""
    from gearpi.checkpoint import Checkpointer, Every, Interrupted

    cfg = load_config(PAPER_TOML, ["time.end=0.3", "pi.dt=0.01", *noise,
                                   "pi.active_threshold=1e-6"])
    ref = solve_pi(cfg, progress=False)
    assert float(ref["step_loss_dropped"].sum()) > 0.0

    class StopAt5(Checkpointer):
        def after_step(self, state_fn, n=1, stats=None):
            if stats["step"] == 5:
                self.stop_signal = signal.SIGINT
            super().after_step(state_fn, n, stats)

    ck = StopAt5(tmp_path, cfg.to_toml(), "pi", Every(steps=1000))
    with pytest.raises(Interrupted):
        solve_pi(cfg, progress=False, checkpoint=ck)
    again = solve_pi(cfg, progress=False,
                     checkpoint=Checkpointer(tmp_path, cfg.to_toml(), "pi", resume=True))
    for name in ref.variables:
        assert ref[name].values.tobytes() == again[name].values.tobytes(), name


def test_active_run_is_bit_identical_on_any_thread_count():
    import numba as nb

    counts = sorted({1, min(2, nb.config.NUMBA_NUM_THREADS)})
    if len(counts) < 2:
        pytest.skip("numba has one thread here")
    cfg = load_config(PAPER_TOML, ["time.end=0.3", *GRID_3D, "pi.active_threshold=1e-6",
                                   "model.case='D'", "pi.adapt_box=true"])
    threads = nb.get_num_threads()
    try:
        runs = []
        for k in counts:
            nb.set_num_threads(k)
            runs.append(solve_pi(cfg, progress=False))
    finally:
        nb.set_num_threads(threads)
    a, b = runs
    for v in a.data_vars:
        assert np.array_equal(a[v].values, b[v].values), v


def test_first_passage_with_the_active_set_matches_dense():
    """[first_passage] absorption on the active tiles: the survival differs from the dense
    run's by at most the dropped mass (the same argument as the marginals)."""
    sets = ["time.end=1.0", *GRID_3D, "first_passage.event='below'", "first_passage.level=-0.5"]
    dense, act = _pair(sets, 1e-7)
    drop = float(act["step_loss_dropped"].sum())
    assert drop > 1e-9
    name = next(v for v in dense.data_vars if "survival" in v)
    assert np.abs(dense[name].values - act[name].values).max() <= 1.2 * drop + 1e-10


def test_first_passage_with_the_active_set_books_only_the_dropped_survivors():
    """[first_passage] with the active set: a dropped tile next to the level holds ghost
    values (the density's extension into the event region, pi.absorb), which are not
    probability. The loss ``dropped`` is the survivors' mass of the dropped tiles, so the
    survivors' mass of the engine's field equals the survival it reports (to rounding: 1e-12
    over ~100 steps of sums of ~1). Booking the dropped ghosts as well (the old rule) left
    the field 1.9e-8 above the reported survival here."""
    cfg = load_config(PAPER_TOML, ["time.end=1.0", *GRID_3D, "first_passage.event='below'",
                                   "first_passage.level=-0.5", "pi.active_threshold=1e-5"])
    eng = PIEngine(cfg)
    eng.run(progress=False)
    h = eng.history
    assert sum(h["loss_dropped"]) > 1e-7  # something was dropped
    survivors = eng.red.mass(eng.fp.surviving(eng.p, eng.box[0]))
    assert abs(survivors - h["mass"][-1]) < 1e-12, survivors - h["mass"][-1]


# -- the kernels ----------------------------------------------------------------------------
def test_prefilter_on_tile_regions_matches_the_full_prefilter_to_the_ring_decay():
    """Data on scattered tiles (an L-shaped group, a lone tile, a slice without any), zero
    elsewhere: the tile-region prefilter's coefficients equal the full-slice ones to
    rho^16 relative (cubic 0.268^16 = 7e-10, quintic 0.431^16 = 1.4e-6; x4 for the two
    passes' sum and the corner), are exactly 0 outside the x2 pass's tiles, and stale values
    of the last call's tiles are cleared. The bound is not vacuous: the difference is above
    rho^24 (a ring of 16 nodes, not 24 or more, cuts the decay)."""
    rng = np.random.default_rng(3)
    n1, n2 = 150, 120
    S = 3
    p = np.zeros((S, n1, n2))
    mask = np.zeros((S, -(-n1 // TILE), -(-n2 // TILE)), bool)
    for a, b in ((3, 2), (4, 2), (4, 3)):  # an L of three tiles in slice 0
        mask[0, a, b] = True
        p[0, a * TILE:(a + 1) * TILE, b * TILE:(b + 1) * TILE] = rng.random((TILE, TILE))
    mask[1, 6, 1] = True
    p[1, 96:112, 16:32] = rng.random((16, 16))
    mask[1, 9, 7] = True  # the last, partial tile row and column
    p[1, 144:, 112:] = rng.random((6, 8))
    for order, rho in ((3, 0.268), (5, 0.431)):
        f1, f2 = band_factors(n1, order), band_factors(n2, order)
        full = new_coefficients(S, n1, n2)
        prefilter_slices(p, full, f1, f2)
        part = new_coefficients(S, n1, n2)  # stale node values must be cleared (nothing
        part[:, PAD_LO:PAD_LO + n1, PAD_LO:PAD_LO + n2] = 7.0  # writes the zero padding)
        r1, r2 = prefilter_regions(mask, 1)
        prefilter_tiles(p, part, f1, f2, r1, r2, np.ones_like(mask))
        scale = np.abs(full).max()
        diff = np.abs(part - full).max()
        assert diff <= 4.0 * rho**TILE * scale, (order, diff / scale)
        assert diff >= rho**24 * scale, (order, diff / scale)
        node = np.repeat(np.repeat(r2, TILE, 1), TILE, 2)[:, :n1, :n2]
        outside = np.ones(part.shape, bool)
        outside[:, PAD_LO:PAD_LO + n1, PAD_LO:PAD_LO + n2] = ~node
        assert not np.any(part[outside]), order
        assert not np.any(part[2]), order
        # a second call on other tiles: the first call's coefficients are cleared
        moved = np.zeros_like(mask)
        moved[0, 0, 0] = True
        q = np.zeros_like(p)
        q[0, :TILE, :TILE] = 1.0
        m1, m2 = prefilter_regions(moved, 1)
        prefilter_tiles(q, part, f1, f2, m1, m2, r2)
        ref = new_coefficients(S, n1, n2)
        prefilter_slices(q, ref, f1, f2)
        assert np.abs(part - ref).max() <= 4.0 * rho**TILE * np.abs(ref).max(), order


def test_dilate_reaches_exactly_the_tiles_within_the_distance():
    """Against a brute-force check of tile-rectangle distances, same box and a moved one."""
    from gearpi.grid import Axis

    rng = np.random.default_rng(5)
    old = (Axis("x1", -2.0, 3.0, 101), Axis("x2", -2.0, 2.0, 81))
    for new in (old, (Axis("x1", -1.0, 2.5, 90), Axis("x2", -1.5, 2.5, 70))):
        src = rng.random((3, 7, 6)) < 0.1
        B1, B2 = -(-new[0].n // TILE), -(-new[1].n // TILE)
        out = np.empty((3, B1, B2), bool)
        r1, r2 = 0.13, 0.31
        dilate(src, geometry(*old), geometry(*new), TILE, r1, r2, 0, out)

        def span(a, b, n):  # node positions of tile b
            i = np.arange(b * TILE, min((b + 1) * TILE, n))
            return a.min + i * a.h

        for s in range(3):
            for a in range(B1):
                for b in range(B2):
                    y1, y2 = span(new[0], a, new[0].n), span(new[1], b, new[1].n)
                    hit = False
                    for u, v in zip(*np.nonzero(src[s]), strict=True):
                        x1, x2 = span(old[0], u, old[0].n), span(old[1], v, old[1].n)
                        # a source node within the reach, rounded out to whole nodes
                        d1 = max(x1.min() - y1.max(), y1.min() - x1.max(), 0.0)
                        d2 = max(x2.min() - y2.max(), y2.min() - x2.max(), 0.0)
                        hit |= d1 <= r1 + old[0].h and d2 <= r2 + old[1].h
                    want_strict = any(
                        max(span(old[0], u, old[0].n).min() - y1.max(),
                            y1.min() - span(old[0], u, old[0].n).max(), 0.0) <= r1
                        and max(span(old[1], v, old[1].n).min() - y2.max(),
                                y2.min() - span(old[1], v, old[1].n).max(), 0.0) <= r2
                        for u, v in zip(*np.nonzero(src[s]), strict=True))
                    if want_strict:  # everything within the reach is found
                        assert out[s, a, b], (s, a, b)
                    if out[s, a, b]:  # and nothing beyond the reach plus one node
                        assert hit, (s, a, b)



def test_forward_tiles_contain_the_rk4_image_of_every_node():
    """Every node of a source tile, moved by the chain's RK4 gear step (case D, backlash on,
    the widest slice loadings of an F1 grid), lands in a marked destination tile, or more
    than the support halo outside the destination box; a moved box too."""
    from gearpi.grid import Axis
    from gearpi.model.sde import gear_rk4_step
    from gearpi.pi.active import forward_tiles
    from gearpi.pi.pullback import step_constants

    cfg = load_config(PAPER_TOML, ["model.case='D'", "noise.preset='F1'"])
    gp = cfg.gear().params()
    fs = np.array([-4.0, 0.0, 3.5])
    rng = np.random.default_rng(11)
    old = (Axis("x1", -2.5, 2.85, 161), Axis("x2", -1.7, 1.5, 129))
    for new, t, dt in ((old, 3.3, 0.1), ((Axis("x1", -2.0, 2.5, 150),
                                          Axis("x2", -1.5, 1.4, 120)), 7.9, 0.2)):
        src = rng.random((3, 11, 9)) < 0.15
        _, _, Lf, kf = step_constants(t, dt, fs, gp)
        out = np.empty((3, -(-new[0].n // TILE), -(-new[1].n // TILE)), bool)
        forward_tiles(src, geometry(*old), geometry(*new), TILE, dt, Lf.min(axis=1),
                      Lf.max(axis=1), kf.min(), kf.max(), 2 * gp.zeta, gp.backlash, 0.0, 0,
                      out)
        n_in = 0
        for s, a, b in zip(*np.nonzero(src), strict=True):
            i = np.arange(a * TILE, min((a + 1) * TILE, old[0].n))
            j = np.arange(b * TILE, min((b + 1) * TILE, old[1].n))
            x1, x2 = np.meshgrid(old[0].nodes[i], old[1].nodes[j], indexing="ij")
            for u, v in zip(x1.ravel(), x2.ravel(), strict=True):
                y1, y2 = gear_rk4_step(t, dt, u, v, fs[s], gp)
                k1 = int(round((y1 - new[0].min) / new[0].h))
                k2 = int(round((y2 - new[1].min) / new[1].h))
                if 0 <= k1 < new[0].n and 0 <= k2 < new[1].n:
                    n_in += 1
                    assert out[s, k1 // TILE, k2 // TILE], (s, u, v, y1, y2)
        assert n_in > 1000


def test_the_loss_guard_names_the_threshold_for_dropped_mass():
    from gearpi.grid import resolve_grid
    from gearpi.guards import GuardError, loss_messages

    grid = resolve_grid(load_config(PAPER_TOML))
    with pytest.raises(GuardError, match="active_threshold"):
        loss_messages({"dropped": 0.02, "x1_lo": 0.0}, grid)


def test_the_progress_bar_shows_the_active_node_count():
    import io

    from tqdm import tqdm

    from gearpi.pi.solver import _show

    for active, want in ((1234567, "active=1,234,567"), (None, None)):
        out = io.StringIO()
        bar = tqdm(total=10.0, file=out, mininterval=0.0)
        _show(bar, 1.0, 2.0, 10, 0.999, 1.0, active)
        bar.refresh()
        bar.close()
        assert (want in out.getvalue()) if want else ("active" not in out.getvalue())
