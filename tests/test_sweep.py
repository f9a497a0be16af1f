"""Batches and Dask sweeps (flexarm.analysis.batch / .sweep). Single-mass arm: ~0.3 s a run."""

from __future__ import annotations

import argparse
import json
import math

import flexarm
import numpy as np
import pandas as pd
import pytest

from flexarm.analysis.batch import (RECORD_COLUMNS, Scenario, ScenarioError, run_batch,
                                    run_scenario)
from flexarm.analysis.sweep import (add_sweep_command, default_chunk_size, parse_range,
                                    random_scenarios, read_sweep, run_sweep, scenario_grid,
                                    sweep_map_figure, sweep_scatter_figure, write_sweep)
from flexarm.errors import FlexarmError, UnitError

# wall_time_s is the only column allowed to differ between two executions
COMPARED = [c for c in RECORD_COLUMNS if c != "wall_time_s"]


@pytest.fixture(scope="module")
def scenarios():
    grid = scenario_grid("single-mass", [0.054, 0.142], ["nominal", "adaptive"])
    return grid + [Scenario("no-such-arm", 0.05, "nominal"),
                   Scenario("single-mass", 0.1, "adaptive", friction_scale=2.0,
                            mass_noise_rad=2e-4, seed=3)]


@pytest.fixture(scope="module")
def serial(scenarios):
    return run_batch(scenarios, workers=1)


# --------------------------------------------------------------------------- Scenario

@pytest.mark.parametrize("field, value, match", [
    ("payload_kg", 0.0, r"payload_kg: expected a finite number > 0 kg, got 0\.0"),
    ("payload_kg", "54g", r"payload_kg: .*got '54g'"),
    ("payload_kg", math.inf, r"payload_kg: .*got inf"),
    ("controller", "pid", r"controller: expected one of nominal, adaptive, zv, zvd, ei, robust, oracle, got 'pid'"),
    ("friction_scale", -1.0, r"friction_scale: expected a finite number >= 0, got -1\.0"),
    ("mass_noise_rad", math.nan, r"mass_noise_rad: expected a finite number >= 0 rad, got nan"),
    ("seed", 1.5, r"seed: expected an integer >= 0, got 1\.5"),
    ("seed", -2, r"seed: expected an integer >= 0, got -2"),
    ("seed", True, r"seed: expected an integer >= 0, got True"),
    ("arm", "", r"arm: expected a preset name or an arm file path"),
    ("arm", 3, r"arm: .*got 3"),
])
def test_scenario_validation(field, value, match):
    kwargs = {"arm": "single-mass", "payload_kg": 0.054, "controller": "adaptive", field: value}
    with pytest.raises(ScenarioError, match=match) as info:
        Scenario(**kwargs)
    assert isinstance(info.value, FlexarmError)


def test_scenario_normalises_and_is_frozen():
    s = Scenario("single-mass", 1, "nominal", friction_scale=2, seed=np.int64(4))
    assert (s.payload_kg, s.friction_scale, s.seed) == (1.0, 2.0, 4)
    assert type(s.seed) is int
    with pytest.raises(AttributeError):
        s.payload_kg = 2.0


# --------------------------------------------------------------------------- parse_range

@pytest.mark.parametrize("text, unit, expected", [
    ("20g:200g:10", "kg", [0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2]),
    ("54g,133g", "kg", [0.054, 0.133]),
    ("54 g", "kg", [0.054]),
    ("0.1mrad", "rad", [1e-4]),
    ("0:0.5mrad:3", "rad", [0.0, 2.5e-4, 5e-4]),
    ("1,2", "dimensionless", [1.0, 2.0]),
    ("0.5:2:4", "dimensionless", [0.5, 1.0, 1.5, 2.0]),
    ("200g:100g:3", "kg", [0.2, 0.15, 0.1]),
    ("0.1", "kg", [0.1]),
])
def test_parse_range(text, unit, expected):
    assert parse_range(text, unit, "--x") == pytest.approx(expected, rel=1e-12, abs=0)


@pytest.mark.parametrize("text, match", [
    ("20m:200g:10", r"^--payload: '20m' has units of \[length\]"),
    ("20:200g:10", r"^--payload: .*units on one endpoint only"),
    ("20g:200g", r"^--payload: expected start:stop:count"),
    ("20g:200g:1", r"^--payload: the count .* must be an integer >= 2"),
    ("20g:200g:ten", r"^--payload: the count .* must be an integer >= 2, got 'ten'"),
    ("54g,,133g", r"^--payload: empty item"),
    ("", r"^--payload: expected a value"),
    ("heavy", r"^--payload: cannot read 'heavy'"),
    ("0g:100g:3", r"^--payload: expected values > 0 kg"),
])
def test_parse_range_errors(text, match):
    with pytest.raises(UnitError, match=match):
        parse_range(text, "kg", "--payload", positive=True)


def test_scenario_grid_order_and_size():
    grid = scenario_grid("single-mass", [0.05, 0.1], ["nominal", "adaptive"],
                         friction_scales=(1.0, 2.0), noises=(1e-4,), seeds=range(2))
    assert len(grid) == 2 * 2 * 2 * 2
    assert grid[0] == Scenario("single-mass", 0.05, "nominal", 1.0, 1e-4, 0)
    assert grid[1].seed == 1 and grid[2].controller == "adaptive" and grid[4].payload_kg == 0.1
    assert grid[8].friction_scale == 2.0
    with pytest.raises(ScenarioError, match="payloads: expected at least one value"):
        scenario_grid("single-mass", [], ["nominal"])


def test_default_chunk_size():
    assert default_chunk_size(6, 2) == 3       # one task per worker, not 6 tiny ones
    assert default_chunk_size(40, 2) == 5      # ceil(40 / 8)
    assert default_chunk_size(10_000, 2) == 256  # capped
    assert default_chunk_size(1000, 2) == 125
    assert default_chunk_size(1, 4) == 1


# --------------------------------------------------------------------------- batches

def test_run_scenario_record():
    record = run_scenario(Scenario("single-mass", 0.054, "adaptive"))
    assert list(record) == [c for c in RECORD_COLUMNS if c != "scenario_index"]
    assert record["stable"] is True and record["error"] is None
    assert record["duration_s"] == pytest.approx(2.1, abs=0.05)
    assert record["wall_time_s"] > 0 and record["friction_scale"] == 1.0


def test_failing_scenario_is_an_error_row(serial):
    row = serial.iloc[4]
    assert row["arm"] == "no-such-arm"
    assert not row["stable"]
    assert "arm: unknown preset 'no-such-arm'" in row["error"]
    assert math.isnan(row["rms_tip_error_rad"])


def test_run_batch_order_and_columns(scenarios, serial):
    assert list(serial.columns) == list(RECORD_COLUMNS)
    assert list(serial["scenario_index"]) == list(range(len(scenarios)))
    assert list(serial["payload_kg"]) == [s.payload_kg for s in scenarios]
    assert list(serial["controller"]) == [s.controller for s in scenarios]
    assert list(serial["seed"]) == [s.seed for s in scenarios]
    good = serial[serial["error"].isna()]
    assert len(good) == len(scenarios) - 1 and good["stable"].all()


def test_run_batch_independent_of_workers(scenarios, serial):
    parallel = run_batch(scenarios, workers=2)
    pd.testing.assert_frame_equal(serial[COMPARED], parallel[COMPARED], check_exact=True)


def test_batch_records_are_those_of_simulate(scenarios, serial):
    """A batch row is exactly the record of ``flexarm.simulate`` on the scenario's actual
    arm with a freshly built nominal controller: the batch adds no engine of its own."""
    from flexarm.analysis.metrics import run_record

    for index in (0, 1):
        s = scenarios[index]
        nominal = flexarm.load_arm(s.arm)
        actual = nominal.with_tip_mass(s.payload_kg)
        actual = actual.with_motor(actual.motor.with_friction_scale(s.friction_scale))
        result = flexarm.simulate(actual, flexarm.build_controller(nominal, s.controller),
                                  seed=s.seed, sensors=flexarm.Sensors(mass_noise=s.mass_noise_rad))
        record = run_record(result, experiment="sweep", figure=None, controller=s.controller)
        for key in ("rms_tip_error_rad", "max_tip_error_rad", "max_current_A", "stable"):
            assert serial.loc[index, key] == record[key], key


def test_random_scenarios_are_reproducible_and_in_range():
    a = random_scenarios("single-mass", ["nominal", "adaptive"], samples=50,
                         payloads=[0.02, 0.2], friction_scales=[0.5, 2.0], noises=[1e-4], seed=3)
    b = random_scenarios("single-mass", ["nominal", "adaptive"], samples=50,
                         payloads=[0.02, 0.2], friction_scales=[0.5, 2.0], noises=[1e-4], seed=3)
    c = random_scenarios("single-mass", ["nominal", "adaptive"], samples=50,
                         payloads=[0.02, 0.2], friction_scales=[0.5, 2.0], noises=[1e-4], seed=4)
    assert a == b and a != c
    assert len(a) == 100
    assert [s.controller for s in a[:4]] == ["nominal", "adaptive", "nominal", "adaptive"]
    assert all(a[2 * i].payload_kg == a[2 * i + 1].payload_kg for i in range(50))  # paired
    payloads = np.array([s.payload_kg for s in a])
    assert payloads.min() >= 0.02 and payloads.max() <= 0.2 and np.ptp(payloads) > 0.15
    assert {s.mass_noise_rad for s in a} == {1e-4}
    assert len({s.seed for s in a}) == 50
    with pytest.raises(ScenarioError, match="samples: expected an integer >= 1, got 0"):
        random_scenarios("single-mass", "nominal", samples=0, payloads=[0.05])


def test_sweep_scatter_figure(tmp_path):
    # payloads the nominal controller (100 rad/s filter: stable above ~41 g) also holds
    table = run_batch(random_scenarios("single-mass", ["nominal", "adaptive"], samples=3,
                                       payloads=[0.045, 0.1], friction_scales=[1.0, 2.0]),
                      workers=1)
    figure = sweep_scatter_figure(table)
    axes = figure.axes
    assert [ax.get_title() for ax in axes[:2]] == ["nominal (3 runs)", "adaptive (3 runs)"]
    assert axes[0].get_xlabel() == "tip mass incl. payload [g]"
    assert axes[0].get_ylabel().endswith("[mrad]")
    assert "clipped" not in figure.get_suptitle()
    figure.savefig(tmp_path / "scatter.png")
    assert (tmp_path / "scatter.png").stat().st_size > 10_000
    with pytest.raises(ScenarioError, match="empty"):
        sweep_scatter_figure(table.iloc[:0])


def test_sweep_scatter_figure_marks_clipped_runs():
    rows = [{"arm": "single-mass", "payload_kg": 0.02 + 0.01 * i, "controller": c,
             "friction_scale": 1.0 + (i % 2), "stable": True, "error": None,
             "rms_tip_error_rad": 1e-3 * (1 + i)} for i in range(10) for c in ("nominal", "adaptive")]
    rows += [{"arm": "single-mass", "payload_kg": 0.01, "controller": "nominal",
              "friction_scale": 1.0, "stable": False, "error": None, "rms_tip_error_rad": v}
             for v in (8.0, 8.6, 9.0)]  # diverged: rad
    rows.append({"arm": "single-mass", "payload_kg": 0.012, "controller": "nominal",
                 "friction_scale": 1.0, "stable": False, "error": None,
                 "rms_tip_error_rad": 0.02})  # unstable, but on the scale
    rows.append({"arm": "single-mass", "payload_kg": 0.012, "controller": "adaptive",
                 "friction_scale": 1.0, "stable": False, "error": "boom",
                 "rms_tip_error_rad": math.nan})  # failed: no value, clipped too
    figure = sweep_scatter_figure(pd.DataFrame(rows))
    nominal, adaptive = figure.axes[:2]
    clip = 10 * 10.0  # ten times the worst stable run [mrad]
    labels = [t.get_text() for t in nominal.get_legend().get_texts()]
    assert labels == ["stable (10)", "unstable or failed (1)",
                      "unstable, off the scale: 3 clipped to 100 mrad, median 8.6 rad"]
    assert [t.get_text() for t in adaptive.get_legend().get_texts()] == [
        "stable (10)", "unstable, off the scale: 1 clipped to 100 mrad"]
    clipped = nominal.collections[2]
    assert clipped.get_paths() and np.allclose(clipped.get_offsets()[:, 1], clip)
    assert nominal.get_title() == "nominal (14 runs, 3 clipped)"
    assert "4 unstable runs clipped to 100 mrad" in figure.get_suptitle()
    assert any(np.allclose(line.get_ydata(), clip) for line in nominal.get_lines())


def test_run_batch_rejects_bad_input():
    with pytest.raises(ScenarioError, match="workers: expected an integer >= 1, got 0"):
        run_batch([Scenario("single-mass", 0.05, "nominal")], workers=0)
    with pytest.raises(ScenarioError, match=r"scenarios\[0\]: expected a Scenario"):
        run_batch([{"arm": "single-mass"}], workers=1)
    assert list(run_batch([], workers=1).columns) == list(RECORD_COLUMNS)


# --------------------------------------------------------------------------- Dask sweep

def test_run_sweep_local_cluster_matches_batch(scenarios, serial, tmp_path):
    out = tmp_path / "sub" / "sweep.parquet"
    table = run_sweep(scenarios, workers=2, progress=False, out=out, engine="dask")
    pd.testing.assert_frame_equal(serial[COMPARED], table[COMPARED], check_exact=True)
    assert table.attrs["partial"] is False
    written = pd.read_parquet(out)
    assert list(written.columns) == [*RECORD_COLUMNS, "partial"]
    assert not written["partial"].any()
    pd.testing.assert_frame_equal(written[COMPARED], table[COMPARED], check_exact=True,
                                  check_dtype=False)
    assert read_sweep(out).attrs == {"partial": False, "completed": 6, "total": 6}


def test_ctrl_c_leaves_one_line(monkeypatch, capfd, tmp_path):
    """Ctrl-C in a terminal signals the whole process group: the workers too. Simulated:
    SIGINT to every worker process, then KeyboardInterrupt in this one, after the first
    finished task. The user sees the one line saying what was written."""
    import os
    import signal

    import distributed

    real = distributed.as_completed

    def interrupted(futures, **kwargs):
        iterator = real(futures, **kwargs)
        yield next(iterator)
        client = futures[0].client
        for pid in client.run(os.getpid).values():
            os.kill(pid, signal.SIGINT)
        import time
        time.sleep(0.5)  # let the workers react to it, as they would in a terminal
        raise KeyboardInterrupt

    monkeypatch.setattr(distributed, "as_completed", interrupted)
    out = tmp_path / "partial.csv"
    grid = scenario_grid("single-mass", [0.03, 0.054, 0.1, 0.142], ["nominal", "adaptive"],
                         seeds=range(3))
    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid, workers=2, chunk_size=1, out=out, engine="dask")
    err = capfd.readouterr().err
    table = read_sweep(out)
    assert table.attrs["partial"] is True and table.attrs["total"] == 24
    assert 1 <= len(table) < 24
    lines = [line for line in err.replace("\r", "\n").splitlines()
             if line.strip() and not line.startswith("sweep:")]  # the tqdm bar's redraws
    assert lines == [f"flexarm: interrupted; wrote {len(table)} of 24 runs to {out} (partial)"], err


def test_a_small_sweep_runs_in_this_process_and_matches_batch(scenarios, serial, monkeypatch):
    import distributed

    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started for a small sweep")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    for engine in ("auto", "local"):
        table = run_sweep(scenarios, workers=2, progress=False, engine=engine)
        pd.testing.assert_frame_equal(serial[COMPARED], table[COMPARED], check_exact=True)


def test_auto_hands_the_rest_to_a_cluster_when_that_pays(scenarios, serial, monkeypatch):
    """With no start-up cost and no probe time, ``auto`` projects after the second run
    of a kind and hands every run left to the cluster: the same table."""
    import distributed

    from flexarm.analysis.sweep import engine as sweep

    started = []
    real = distributed.LocalCluster

    def counted(*args, **kwargs):
        started.append(kwargs["n_workers"])
        return real(*args, **kwargs)

    monkeypatch.setattr(distributed, "LocalCluster", counted)
    monkeypatch.setattr(sweep, "LOCAL_PROBE_S", 0.0)
    monkeypatch.setattr(sweep, "CLUSTER_OVERHEAD_S", 0.0)
    local = []
    real_chunk = sweep.run_chunk
    monkeypatch.setattr(sweep, "run_chunk", lambda chunk: local.append(chunk) or real_chunk(chunk))
    table = run_sweep(scenarios, workers=2, progress=False)
    assert started == [2] and 2 <= len(local) < len(scenarios)
    pd.testing.assert_frame_equal(serial[COMPARED], table[COMPARED], check_exact=True)


def test_a_cluster_pays_past_its_start_up():
    """Two workers halve the runs left: worth it past twice the start-up cost (10 s);
    one worker never is."""
    from flexarm.analysis.sweep import CLUSTER_OVERHEAD_S, _worth_a_cluster

    assert CLUSTER_OVERHEAD_S == 5.0
    assert not _worth_a_cluster(9.9, 2) and _worth_a_cluster(10.1, 2)
    assert _worth_a_cluster(7.6, 3) and not _worth_a_cluster(7.4, 3)
    assert not _worth_a_cluster(1e9, 1)


def test_ctrl_c_in_this_process_writes_the_runs_done(monkeypatch, capsys, tmp_path):
    from flexarm.analysis.sweep import engine as sweep

    calls = []
    real_chunk = sweep.run_chunk

    def interrupted(chunk):
        calls.append(chunk)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real_chunk(chunk)

    monkeypatch.setattr(sweep, "run_chunk", interrupted)
    out = tmp_path / "partial.csv"
    grid = scenario_grid("single-mass", [0.054, 0.1], ["nominal", "zvd"])
    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid, out=out, engine="local")
    table = read_sweep(out)
    assert table.attrs == {"partial": True, "completed": 2, "total": 4}
    assert f"wrote 2 of 4 runs to {out} (partial)" in capsys.readouterr().err


def test_run_sweep_checks_arguments_before_starting(scenarios, tmp_path):
    with pytest.raises(ScenarioError, match=r"out: expected the path of a \.parquet or \.csv file"):
        run_sweep(scenarios, out=tmp_path / "x.json")
    with pytest.raises(ScenarioError, match="chunk_size: expected an integer >= 1"):
        run_sweep(scenarios, chunk_size=0)
    with pytest.raises(ScenarioError, match="engine: expected one of auto, local, dask, got 'threads'"):
        run_sweep(scenarios, engine="threads")


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".CSV"])
def test_sweep_table_round_trip(serial, tmp_path, suffix):
    path = tmp_path / f"table{suffix}"
    write_sweep(serial, path, partial=True, total=9)
    back = read_sweep(path)
    assert back.attrs == {"partial": True, "completed": len(serial), "total": 9}
    assert list(back.columns) == list(RECORD_COLUMNS)
    # every float bit for bit, missing text None, the failed row's message intact
    pd.testing.assert_frame_equal(back, serial, check_exact=True, check_dtype=False)
    assert back["error"].notna().sum() == 1 and back["figure"].isna().all()
    assert back["stable"].dtype == bool
    if suffix.lower() == ".csv":
        text = path.read_text(encoding="utf-8")
        assert text.startswith(",".join([*RECORD_COLUMNS, "partial"]) + "\n")  # header first
        assert repr(float(serial["rms_tip_error_rad"].iloc[0])) in text  # full precision
        sidecar = path.with_name(path.name + ".json")
        assert json.loads(sidecar.read_text()) == {"partial": True, "completed": len(serial),
                                                   "total": 9}


@pytest.mark.parametrize("partial", [False, True])
def test_pandas_reads_the_csv_table_as_it_is(serial, tmp_path, partial):
    """``pandas.read_csv`` with no options gives the table: one row per run, the record
    columns and ``partial``; floats bit for bit (pandas 3 parses them round-trip)."""
    path = tmp_path / "s.csv"
    write_sweep(serial, path, partial=partial, total=9)
    plain = pd.read_csv(path)
    assert plain.shape == (len(serial), len(RECORD_COLUMNS) + 1)
    assert list(plain.columns) == [*RECORD_COLUMNS, "partial"]
    assert plain["partial"].dtype == bool and (plain["partial"] == partial).all()
    assert plain["stable"].dtype == bool
    np.testing.assert_array_equal(plain["stable"], serial["stable"])
    np.testing.assert_array_equal(plain["controller"], serial["controller"])
    for column in ("payload_kg", "rms_tip_error_rad", "max_current_A", "settling_time_s",
                   "wall_time_s"):
        np.testing.assert_array_equal(plain[column], serial[column].astype(float), err_msg=column)
    # the counterpart that can fail: the former first line broke exactly this
    legacy = tmp_path / "legacy.csv"
    legacy.write_text('# flexarm.sweep: {"partial": false}\n' + path.read_text())
    assert pd.read_csv(legacy).shape != plain.shape


def test_a_csv_without_its_sidecar_and_a_legacy_csv_read_back(serial, tmp_path):
    path = tmp_path / "s.csv"
    write_sweep(serial, path, partial=True, total=9)
    path.with_name("s.csv.json").unlink()
    back = read_sweep(path)  # the partial column says what it can
    assert back.attrs == {"partial": True, "completed": len(serial)}
    assert list(back.columns) == list(RECORD_COLUMNS)
    write_sweep(serial, path, partial=False, total=len(serial))
    path.with_name("s.csv.json").unlink()
    assert read_sweep(path).attrs == {"partial": False, "completed": len(serial),
                                      "total": len(serial)}
    # a table written before the sidecar: metadata on a first '#' line, no partial column
    legacy = tmp_path / "legacy.csv"
    legacy.write_text('# flexarm.sweep: {"partial": true, "completed": %d, "total": 9}\n'
                      % len(serial) + serial.to_csv(index=False, lineterminator="\n"))
    old = read_sweep(legacy)
    assert old.attrs == {"partial": True, "completed": len(serial), "total": 9}
    pd.testing.assert_frame_equal(old, serial, check_exact=True, check_dtype=False)


def test_a_sidecar_that_disagrees_with_its_table_is_refused(serial, tmp_path):
    path = tmp_path / "s.csv"
    write_sweep(serial, path, partial=False, total=len(serial))
    sidecar = path.with_name("s.csv.json")
    sidecar.write_text(json.dumps({"partial": True, "completed": len(serial), "total": 9}))
    with pytest.raises(ScenarioError, match=r"column 'partial' is False but the metadata says "
                                            r"partial True"):
        read_sweep(path)
    sidecar.write_text(json.dumps({"partial": False, "completed": 99, "total": 99}))
    with pytest.raises(ScenarioError, match=rf"{len(serial)} rows but the metadata says 99"):
        read_sweep(path)
    sidecar.write_text("{not json")
    with pytest.raises(ScenarioError, match=r"s\.csv\.json: cannot read the sweep metadata"):
        read_sweep(path)


def test_run_sweep_writes_csv_without_scenarios(tmp_path):
    out = tmp_path / "empty.csv"
    run_sweep([], out=out, progress=False)
    back = read_sweep(out)
    assert len(back) == 0 and list(back.columns) == list(RECORD_COLUMNS)
    assert back.attrs == {"partial": False, "completed": 0, "total": 0}


# --------------------------------------------------------------------------- figure

def _synthetic(frictions, noises):
    rows = []
    for f in frictions:
        for n in noises:
            for p in (0.02, 0.054, 0.142):
                for c in ("nominal", "adaptive"):
                    bad = c == "nominal" and p == 0.02
                    rows.append({"arm": "single-mass", "payload_kg": p, "controller": c,
                                 "friction_scale": f, "mass_noise_rad": n, "seed": 0,
                                 "rms_tip_error_rad": 10.0 if bad else 1e-3 * p / 0.054 * f,
                                 "stable": not bad, "error": None})
    return pd.DataFrame(rows)


def test_sweep_map_figure_friction_axes(tmp_path):
    fig = sweep_map_figure(_synthetic((1.0, 2.0, 3.0), (1e-4,)))
    axes = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in axes] == ["nominal controller", "adaptive controller"]
    assert axes[0].get_ylabel() == "Coulomb friction scale\n[× nominal CF]"
    assert axes[1].get_ylabel() == ""  # the panels share the y axis's meaning
    for ax in axes:
        assert ax.get_xlabel() == "payload (tip mass) [g]"
        assert [t.get_text() for t in ax.get_xticklabels()] == ["20", "54", "142"]
    colorbar = [ax for ax in fig.axes if not ax.get_title()]
    assert len(colorbar) == 1 and "RMS tip error [mrad]" in colorbar[0].get_ylabel()
    assert "stable cells only" in colorbar[0].get_ylabel()
    assert colorbar[0].get_yscale() == "log"
    hatched = [p for p in axes[0].patches if p.get_hatch()]
    assert len(hatched) == 3  # the unstable 20 g column, one cell per friction scale
    assert all(p.get_fill() for p in hatched)  # grey, not the colour map's top colour
    assert not [p for p in axes[1].patches if p.get_hatch()]
    # the colour scale spans the stable cells only: 10 rad is not its top
    mesh = axes[0].collections[0]
    assert mesh.norm.vmax == pytest.approx(1e-3 * 142 / 54 * 3.0 * 1e3)
    assert np.ma.is_masked(mesh.get_array()[0])  # the unstable cell is not coloured
    # its number is readable: on a white label, in rad
    texts = {t.get_text(): t for t in axes[0].texts}
    assert "10 rad" in texts and texts["10 rad"].get_bbox_patch() is not None
    legend = fig.legends[0]
    labels = [t.get_text() for t in legend.get_texts()]
    assert len(labels) == 1 and labels[0].startswith("unstable or failed, any seed (3 cells)")
    assert legend.legend_handles[0].get_hatch() == "////"
    assert "payload × friction scale" in fig.get_suptitle()
    fig.savefig(tmp_path / "map.png", dpi=80)
    assert (tmp_path / "map.png").stat().st_size > 1000
    # the title sits above every axis label (nothing overlaps it)
    renderer = fig.canvas.get_renderer()
    title = fig._suptitle.get_window_extent(renderer)
    for ax in axes:
        assert ax.get_tightbbox(renderer).y1 <= title.y0 + 1


def test_sweep_map_figure_noise_and_single_row(serial):
    fig = sweep_map_figure(_synthetic((1.0,), (1e-4, 5e-4)))
    assert fig.axes[0].get_ylabel() == "mass-angle sensor\nnoise [mrad]"
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ["0.1", "0.5"]
    one_row = sweep_map_figure(serial[(serial["arm"] == "single-mass")
                                      & (serial["friction_scale"] == 1.0)])
    ax = one_row.axes[0]
    assert ax.get_xlabel() == "payload (tip mass) [g]" and ax.get_ylabel() == ""
    assert not one_row.axes[0].patches and not one_row.legends  # all stable: no legend
    with pytest.raises(ScenarioError, match="expected runs of one arm"):
        sweep_map_figure(serial)


# --------------------------------------------------------------------------- CLI wiring

def _cli_args(*argv):
    parser = argparse.ArgumentParser()
    add_sweep_command(parser.add_subparsers(dest="command"))
    return parser.parse_args(["sweep", *argv])


@pytest.mark.parametrize("argv, match", [
    (["single-mass", "--payload", "20m:200g:10"], r"^--payload: '20m' has units of \[length\]"),
    (["single-mass", "--payload", "20:200:10"], r"^--payload: '20' has no unit"),
    (["single-mass", "--payload", "54g", "--noise", "0.001"], r"^--noise: '0.001' has no unit"),
    (["single-mass", "--payload", "54g", "--friction", "2g"], r"^--friction: '2g'"),
    (["single-mass", "--payload", "54g", "--controller", "nominal,pid"], r"^--controller: "),
    (["single-mass", "--payload", "54g", "--seeds", "0"], r"^--seeds: expected an integer >= 1"),
    (["single-mass", "--payload", "54g", "--workers", "two"], r"^--workers: "),
    (["single-mass", "--payload", "54g", "--out", "r.json"], r"^--out: expected a \.parquet or \.csv path"),
    (["single-mass", "--payload", "54g", "--plot", "m.gif"], r"^--plot: expected"),
    (["no-such-arm", "--payload", "54g"], r"^arm: unknown preset"),
    (["single-mass", "--payload", "54g", "--samples", "0"], r"^--samples: expected an integer >= 1"),
    (["single-mass", "--payload", "54g", "--samples", "4", "--seeds", "2"], r"^--samples: .*got both"),
    (["single-mass", "--payload", "54g", "--samples", "4", "--sample-seed", "-1"],
     r"^--sample-seed: expected an integer >= 0"),
])
def test_cli_bad_arguments_raise_flexarm_error(argv, match):
    args = _cli_args(*argv)
    with pytest.raises(FlexarmError, match=match):
        args.func(args)


def test_sweep_tables_get_a_new_files_permissions(tmp_path, serial):
    """Parquet and CSV tables are created with the user's umask, not mkstemp's 0600."""
    import os

    from flexarm.analysis.sweep import write_csv, write_parquet

    old = os.umask(0o022)
    try:
        for write, name in ((write_parquet, "t.parquet"), (write_csv, "t.csv")):
            path = write(serial, tmp_path / name, partial=False, total=len(serial))
            assert path.stat().st_mode & 0o777 == 0o644, name
    finally:
        os.umask(old)
