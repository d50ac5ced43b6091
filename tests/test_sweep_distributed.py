"""Acceptance (issue 9): 36 cells on local processes and on a Dask LocalCluster, same metrics."""

import csv
import json
from pathlib import Path

import pytest

from eval.cli import main

TINY36 = Path(__file__).resolve().parents[1] / "examples" / "sweeps" / "tiny36.toml"


def records(folder: Path) -> dict[str, dict]:
    lines = (folder / "results.jsonl").read_text().splitlines()
    out = {json.loads(line)["hash"]: json.loads(line) for line in lines}
    assert len(out) == len(lines)  # one line per cell
    return out


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    assert main(["sweep", str(TINY36), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    return out


@pytest.mark.slow
def test_local_sweep_writes_every_cell_csv_and_plots(local_run):
    found = records(local_run)
    assert len(found) == 36
    assert all(r["status"] == "ok" for r in found.values())
    with open(local_run / "results.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 36
    assert {row["pipeline.raster.pixel_size_m"] for row in rows} == {"0.025", "0.05", "0.1"}
    assert {row["seed"] for row in rows} == {"0", "1", "2", "3"}
    assert all(float(row["iou"]) > 0.5 for row in rows)
    plots = sorted(p.name for p in (local_run / "plots").glob("*.png"))
    assert plots == [
        "heatmap__contour_error_cm__decimation.target_faces__raster.pixel_size_m.png",
        "line__contour_error_cm__raster.pixel_size_m__by-decimation.target_faces.png"]
    # Table 8's finding holds here too: coarser pixels, larger contour error (mean over seeds)
    mean = {}
    for row in rows:
        mean.setdefault(row["pipeline.raster.pixel_size_m"], []).append(
            float(row["contour_error_cm"]))
    assert sum(mean["0.1"]) / 12 > sum(mean["0.025"]) / 12
    assert json.loads((local_run / "sweep.json").read_text())["n_cells"] == 36


@pytest.fixture
def port_8787_taken():
    """Hold the dashboard's usual port, as another program on the machine may (issue 15)."""
    import socket

    holder = socket.socket()
    try:
        holder.bind(("127.0.0.1", 8787))
        holder.listen()
    except OSError:  # already taken by something else: the condition holds anyway
        pass
    try:
        yield
    finally:
        holder.close()


def local_cluster(distributed, n_workers: int = 2):
    """A LocalCluster on free ports only, so the test runs wherever 8786/8787 are in use.

    ``dashboard_address=None`` is not enough: the scheduler still serves HTTP on 8787 and
    warns when it is taken (an error under pytest's warnings-as-errors); ``":0"`` lets the
    OS choose a free port for it, as ``scheduler_port=0`` does for the scheduler."""
    return distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                    dashboard_address=":0", worker_dashboard_address=None,
                                    scheduler_port=0, host="127.0.0.1")


@pytest.mark.slow
def test_dask_local_cluster_gives_identical_metrics(local_run, tmp_path, port_8787_taken):
    distributed = pytest.importorskip("distributed")  # the test extra installs it
    with local_cluster(distributed) as cluster:
        assert main(["sweep", str(TINY36), "--out", str(tmp_path), "--quiet",
                     "--scheduler", cluster.scheduler_address]) == 0
    local, dask = records(local_run), records(tmp_path)
    assert set(dask) == set(local)
    for key, record in dask.items():
        assert record["metrics"] == local[key]["metrics"], record["params"]
        assert record["params"] == local[key]["params"]
    # the cells did run on the cluster's workers, not in this process
    assert {r["worker"]["pid"] for r in dask.values()}.isdisjoint(
        {r["worker"]["pid"] for r in local.values()})


@pytest.mark.slow
def test_dask_ctrl_c_records_the_cells_that_were_running(tmp_path, port_8787_taken):
    """Ctrl-C on the Dask backend cancels the cells no worker has started and waits for the
    running ones, whose records are kept (as execute's docstring promises)."""
    distributed = pytest.importorskip("distributed")
    from eval.sweep import ResultsLog, execute, load_sweep

    path = tmp_path / "s.toml"
    path.write_text('[base]\nscene = "corner"\nsensor = {resolution = "80x60"}\n'
                    'pipeline = {decimation = {target_faces = 800}}\n[grid]\nseed = "0..7"\n')
    cells = load_sweep(path).cells
    log = ResultsLog(tmp_path / "results.jsonl")
    interrupts = []

    def ctrl_c_after_the_first(record):
        if not interrupts:
            interrupts.append(record["hash"])
            raise KeyboardInterrupt
    with local_cluster(distributed) as cluster:
        with pytest.raises(KeyboardInterrupt):
            execute(cells, log, scheduler=cluster.scheduler_address,
                    on_record=ctrl_c_after_the_first)
    recorded = log.load()
    # the first cell, and the one the other worker was running when Ctrl-C came
    assert len(recorded) >= 2 and interrupts[0] in recorded
    assert len(recorded) < len(cells)  # the cells not started were cancelled
    assert all(r["status"] == "ok" for r in recorded.values())
