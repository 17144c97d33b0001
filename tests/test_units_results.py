"""Physical-unit results that stay right (issue 19): a file already in physical units plotted
and compared in both unit systems, every variable converted or marked, the t_p attribute,
the help text, implausible SI input, numpy scalars and booleans, plot labels."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import ROOT
from gearpi.analysis import compare_results, compare_rows
from gearpi.cli import app
from gearpi.config import ConfigError, config_from_dict, load_config
from gearpi.exact import solve_exact
from gearpi.io import read_result, write_result
from gearpi.model.physical import PlausibilityWarning
from gearpi.plot import fig_result
from gearpi.units import mesh_period, pretty_unit, to_dimensionless, to_physical

EXAMPLE = ROOT / "examples" / "physical_gear.toml"
runner = CliRunner(env={"COLUMNS": "200", "TERMINAL_WIDTH": "200"})
#: one mesh period of the example gear in ms: 60 / (z_g1 n) s
T_P_MS = 1e3 * 60 / (25 * 8800)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """The exact (linear) PDFs of the example gear at 1 and 2 t_p: the model-unit Dataset
    and the path of the same result written in physical units."""
    cfg = load_config(EXAMPLE, ["model.backlash.enabled=false", "time.end=2",
                                "time.save=[1, 2]"])
    ds = solve_exact(cfg)
    path = tmp_path_factory.mktemp("units") / "phys.nc"
    write_result(to_physical(ds), path)
    return ds, path


def test_t_p_is_in_the_units_of_time_and_marked(results):
    ds, path = results
    phys = read_result(path)
    assert ds.attrs["t_p_units"] == "1"
    assert phys.attrs["t_p_units"] == "ms"
    assert phys.attrs["t_p"] == pytest.approx(T_P_MS, rel=1e-12)
    assert mesh_period(phys) == pytest.approx(T_P_MS, rel=1e-12)
    np.testing.assert_allclose(phys.time.values / mesh_period(phys), [1.0, 2.0], rtol=1e-12)
    back = to_dimensionless(phys)
    assert back.attrs["t_p"] == pytest.approx(ds.attrs["t_p"], rel=1e-12)
    assert back.attrs["t_p_units"] == "1"
    # a file of an earlier version: t_p dimensionless and unmarked next to a time in ms
    legacy = phys.assign_attrs(t_p=ds.attrs["t_p"])
    del legacy.attrs["t_p_units"]
    assert mesh_period(legacy) == pytest.approx(T_P_MS, rel=1e-12)


@pytest.mark.parametrize("units", ["physical", "model"])
def test_plot_of_a_physical_file(results, units):
    ds, path = results
    phys = read_result(path)
    fig, axes = fig_result(phys, index=0, units=units)
    title = fig.get_suptitle()
    assert "t = 1 $t_p$" in title, title
    if units == "physical":
        assert f"= {T_P_MS:.4g} ms" in title, title
        assert axes[0, 0].get_xlabel().endswith("[µm]")
        np.testing.assert_allclose(axes[0, 0].get_lines()[0].get_xdata(), phys.x1.values)
    else:  # shown in model units: the dimensionless values under the model's labels
        assert "ms" not in title
        assert axes[0, 0].get_xlabel() == "$x_1 = q$"
        np.testing.assert_allclose(axes[0, 0].get_lines()[0].get_xdata(), ds.x1.values,
                                   rtol=1e-12)
        np.testing.assert_allclose(axes[0, 0].get_lines()[0].get_ydata(),
                                   ds.pdf_x1.values[0], rtol=1e-12)
    # the same title as the model-unit file plotted the same way
    assert fig_result(ds, index=0, units=units)[0].get_suptitle() == title


def test_compare_of_physical_files(results):
    ds, path = results
    phys = read_result(path)
    other = ds.copy(deep=True)
    other["pdf_x1"].values[:] = np.roll(ds["pdf_x1"].values, 3, axis=1)
    rows = compare_rows(phys, to_physical(other))
    assert sorted({r["period"] for r in rows}) == pytest.approx([1.0, 2.0], rel=1e-12)
    # L1 is invariant under the linear change of variables
    model = {(round(r["period"]), r["pdf"]): r["l1"] for r in compare_rows(ds, other)}
    for r in rows:
        assert r["l1"] == pytest.approx(model[(round(r["period"]), r["pdf"])], abs=1e-12)
    table = compare_results(phys, to_physical(other))
    assert "| time [ms] |" in table
    first = next(ln for ln in table.splitlines() if ln.startswith("| 1 |"))
    assert f"| {T_P_MS:.6g} |" in first
    res = runner.invoke(app, ["compare", str(path), str(path)])
    assert res.exit_code == 0, res.output
    assert re.search(r"^\| 2 \| ", res.output, re.M), res.output


@pytest.fixture(scope="module")
def pi_box_result():
    """A short PI run of the example gear with the adaptive box (native_*, box_*, step_*)."""
    from gearpi.api import solve

    cfg = load_config(EXAMPLE, ["time.end=0.1", "pi.dt=0.05", "pi.adapt_box=true",
                                "grid.x1.n=31", "grid.x2.n=25", "grid.x3.n=9"])
    return solve(cfg, "pi", progress=False)


def test_every_variable_is_converted_or_marked(pi_box_result):
    ds = pi_box_result
    phys = to_physical(ds)
    f = {n: phys.attrs[f"units_factor_{n}"] for n in ("time", "x1", "x2")}
    for k in ("x1", "x2"):
        np.testing.assert_allclose(phys[f"native_{k}"], ds[f"native_{k}"] * f[k], rtol=1e-12)
        np.testing.assert_allclose(phys[f"native_pdf_{k}"], ds[f"native_pdf_{k}"] / f[k],
                                   rtol=1e-12)
        for end in ("min", "max"):
            for name in (f"box_{k}_{end}", f"step_box_{k}_{end}"):
                np.testing.assert_allclose(phys[name], ds[name] * f[k], rtol=1e-12)
    for name in ("step_t", "step_dt"):
        np.testing.assert_allclose(phys[name], ds[name] * f["time"], rtol=1e-12)
        assert phys[name].attrs["units"] == "ms"
    assert phys["native_x1"].attrs["units"] == "um"
    assert phys["native_pdf_x2"].attrs["units"] == "s mm-1"
    # each native marginal still integrates to its mass over its own (physical) nodes
    x, p = phys["native_x1"].values[-1], phys["native_pdf_x1"].values[-1]
    assert np.trapezoid(p, x) == pytest.approx(np.trapezoid(ds["native_pdf_x1"].values[-1],
                                                            ds["native_x1"].values[-1]))
    unmarked = [str(n) for n in [*phys.coords, *phys.data_vars]
                if phys[n].dtype.kind in "fiu" and "units" not in phys[n].attrs]
    assert unmarked == []
    left = [str(n) for n in phys.data_vars if phys[n].attrs.get("units") == "1"]
    assert "mass" in left and "p_contact_loss" in left and "step_loss" in left
    assert "model units" in phys["step_defect"].attrs["units_note"]
    back = to_dimensionless(phys)
    for name in ("native_x1", "native_pdf_x1", "box_x2_max", "step_t", "step_box_x1_min"):
        np.testing.assert_allclose(back[name], ds[name], rtol=1e-12)


def _help(*cmd):
    res = runner.invoke(app, [*cmd, "--help"])
    assert res.exit_code == 0, res.output
    return " ".join(res.output.split())  # one line: rich wraps and frames the text


def test_help_keeps_brackets_and_gives_input_units():
    assert "derived from the [physical] gear data" in _help("physical")
    assert "needs a [physical] section" in _help("run")
    assert "[physical]" in _help("plot")
    text = _help("physical")
    for unit in ("kg m^2", "N/m", "N m", "rpm"):
        assert unit in text, unit


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [("d_g1", 70.477, "d_g1 = 70.477 m"), ("d_g2", 140.954, "given in mm"),
     ("speed_rpm", 0.5, "Omega_h")],
)
def test_implausible_si_input_warns_naming_the_mistake(key, value, needle):
    with pytest.warns(PlausibilityWarning) as caught:
        load_config(EXAMPLE, [f"physical.{key}={value}"])
    assert any(needle in str(w.message) for w in caught), [str(w.message) for w in caught]
    res = runner.invoke(app, ["physical", str(EXAMPLE), "--set", f"physical.{key}={value}"])
    assert res.exit_code == 0
    assert any(ln.startswith("warning: ") and needle in ln for ln in res.stderr.splitlines())


def test_plausible_example_gives_no_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        load_config(EXAMPLE)
    assert "warning" not in runner.invoke(app, ["physical", str(EXAMPLE)]).stderr


def test_api_accepts_numpy_scalars_and_refuses_booleans():
    gear = load_config(EXAMPLE).physical.build()
    np_gear = dataclasses.replace(gear, d_g1=np.float32(gear.d_g1), z_g1=np.int64(25),
                                  k_hm=np.float64(gear.k_hm), I_g2=np.int64(1))
    assert type(np_gear.d_g1) is float and type(np_gear.z_g1) is int
    assert np_gear.m_c1 == pytest.approx(dataclasses.replace(gear, I_g2=1.0).m_c1, rel=1e-6)
    for key in ("b", "z_g1", "damping_ratio"):
        with pytest.raises(ValueError, match=f"{key} = True"):
            dataclasses.replace(gear, **{key: True})
    with pytest.raises(ValueError, match="T_g1m = np.True_"):
        dataclasses.replace(gear, T_g1m=np.True_)
    cfg = config_from_dict({"model": {"zeta": np.float32(0.25), "case": "A"},
                            "time": {"end": np.float32(2.0), "save": [np.int64(1), 2]}})
    assert cfg.model.zeta == 0.25 and cfg.time.end == 2.0
    assert "end = 2.0" in cfg.to_toml()  # stored as plain numbers
    for data, key in (({"model": {"zeta": True}}, "model.zeta"),
                      ({"time": {"end": True}}, "time.end"),
                      ({"time": {"save": [True]}}, "time.save"),
                      ({"grid": {"x1": {"n": True}}}, "grid.x1.n")):
        with pytest.raises(ConfigError, match=re.escape(key)):
            config_from_dict(data)
    assert config_from_dict({"model": {"backlash": {"enabled": False}}}).model.backlash \
        .enabled is False


def test_no_citation_of_a_missing_design_document():
    files = [*ROOT.glob("src/**/*.py"), *ROOT.glob("docs/**/*.md"), *ROOT.glob("tests/*.py"),
             *ROOT.glob("*.md"), *ROOT.glob("examples/**/*")]
    needle = "DESIGN" + ".md"
    cited = [str(p.relative_to(ROOT)) for p in files if p.is_file()
             and needle in p.read_text(errors="replace")]
    assert not (ROOT / needle).exists() and cited == []


def test_plot_labels_have_proper_unit_strings(results):
    _, path = results
    fig, axes = fig_result(read_result(path), index=-1, units="physical")
    assert axes[0, 0].get_ylabel() == "$p$ [µm⁻¹]"
    assert axes[0, 1].get_ylabel() == "$p$ [s mm⁻¹]"
    cbar = fig.axes[-1]
    assert cbar.get_ylabel() == "$p(x_1, x_2)$ [µm⁻¹ s mm⁻¹]"
    text = " ".join(ax.get_xlabel() + ax.get_ylabel() for ax in fig.axes)
    assert not re.search(r"\w-1\b", text), text
    assert pretty_unit("N-1 m-1 s") == "N⁻¹ m⁻¹ s" and pretty_unit("um") == "µm"
    assert pretty_unit("s-2") == "s⁻²" and pretty_unit("1") == ""
