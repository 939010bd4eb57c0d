"""grindfmu sweep: the acceptance list of issue 14, on a LocalCluster, in process and on a real two-worker cluster."""
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from distributed import Client
from distributed.diagnostics.plugin import WorkerPlugin
from scipy.stats import truncnorm

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.report.sweep_report import pass_rates, studies_section, write_report
from grindfmu.build_tools.sweep.file import parse_sweep, read_sweep, tomllib
from grindfmu.build_tools.sweep.run import BatchRunner, read_results, run_spec, run_sweep

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
ROBUSTNESS = ROOT / "examples" / "sweep_robustness.toml"
GAIN_MAP = ROOT / "examples" / "sweep_gain_map.toml"
JSON_KEYS = {"samples", "ok", "failed", "ran", "wall_time_s", "samples_per_s", "results"}
META = {"status", "error", "worker", "wall_time_s"}  # columns that may differ between schedulers


def grindfmu(*args, timeout=300, **popen):
    """Run the grindfmu command line in a new process."""
    return subprocess.run([sys.executable, "-m", "grindfmu.build_tools.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, **popen)


def last_json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


def result_columns(rows):
    """Every column but the ones that depend on where and how fast a sample ran."""
    return {k: [r[k] for r in rows] for k in rows[0] if k not in META}


def assert_same_columns(a, b):
    ca, cb = result_columns(a), result_columns(b)
    assert list(ca) == list(cb)
    for name in ca:  # NaN == NaN for a metric that does not apply; otherwise bit-identical
        assert [("nan" if isinstance(x, float) and math.isnan(x) else x) for x in ca[name]] == \
               [("nan" if isinstance(x, float) and math.isnan(x) else x) for x in cb[name]], name


@pytest.fixture(scope="module")
def fmu_dir(fmus):
    return next(iter(fmus.values())).parent


@pytest.fixture(scope="module")
def local_run(tmp_path_factory, fmu_dir):
    """The acceptance command: 16 samples of the robustness study on a LocalCluster of 2 workers."""
    out = tmp_path_factory.mktemp("local") / "S"
    done = grindfmu("sweep", ROBUSTNESS, "--samples", 16, "--workers", 2, "--out", out, "--json",
                    "--fmu-dir", fmu_dir)
    assert done.returncode == 0, done.stderr
    return out, done


# ------------------------------------------------------------------------------------ acceptance

def test_a_local_cluster_sweep_prints_one_json_object_last_and_a_table_with_a_row_per_sample(local_run):
    out, done = local_run
    result = last_json(done.stdout)
    assert JSON_KEYS <= set(result)
    assert result["samples"] == 16 and result["ran"] == 16 and result["ok"] + result["failed"] == 16
    assert result["ok"] == 16 and result["samples_per_s"] > 0
    rows = read_results(result["results"])
    assert Path(result["results"]).name == "results.parquet"
    assert [r["sample"] for r in rows] == list(range(16))
    workers = {r["worker"] for r in rows}
    assert len(workers) == 2 and all(w.startswith("tcp://127.0.0.1:") for w in workers)  # two processes ran it
    assert all(r["wall_time_s"] > 0 for r in rows)
    for name in ("histograms", "scatter", "tornado"):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert re.search(r"\d+/16 \[.*(sample/s|s/sample)\]", done.stderr)  # the tqdm bar shows the rate


def test_rerunning_into_the_same_folder_runs_nothing_and_keeps_the_table(local_run, fmu_dir):
    out, first = local_run
    before = read_results(last_json(first.stdout)["results"])
    again = grindfmu("sweep", ROBUSTNESS, "--samples", 16, "--workers", 2, "--out", out, "--json",
                     "--fmu-dir", fmu_dir)
    assert again.returncode == 0, again.stderr
    result = last_json(again.stdout)
    assert result["ran"] == 0 and result["samples"] == 16
    assert json.dumps(read_results(result["results"])) == json.dumps(before)  # even the wall times: nothing ran


def test_the_synchronous_scheduler_gives_the_same_table_with_a_fresh_instance_per_sample(local_run, fmu_dir,
                                                                                        tmp_path, capsys):
    # batches of 1: every sample on newly instantiated FMUs, against the cluster's batches of 4 with fmi2Reset
    assert main(["sweep", str(ROBUSTNESS), "--samples", "16", "--scheduler", "synchronous", "--batch-size", "1",
                 "--out", str(tmp_path), "--json", "--quiet", "--fmu-dir", str(fmu_dir)]) == 0
    result = last_json(capsys.readouterr().out)
    rows = read_results(result["results"])
    assert {r["worker"] for r in rows} == {f"local:{os.getpid()}"}
    assert_same_columns(rows, read_results(local_run[0] / "results.parquet"))


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1; stopped at the end.

    The scheduler allows one worker death per task (the second gives KilledWorker) and
    gives each worker only the task it runs, as the LocalCluster of grindfmu sweep does.
    """
    folder = tmp_path_factory.mktemp("cluster")
    scheduler_file = folder / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1",
           "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0"}
    dask = [sys.executable, "-m", "dask"]
    log = open(folder / "cluster.log", "w")
    # each in its own process group, so that a nanny and the worker it spawned stop together
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(scheduler_file)], env=env, stdout=log, stderr=log,
                              start_new_session=True)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists():
            assert time.monotonic() < deadline and procs[0].poll() is None, "the scheduler did not start"
            time.sleep(0.05)
        for i in range(2):
            procs.append(subprocess.Popen(
                [*dask, "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1", "--nworkers", "1",
                 "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}"], env=env, stdout=log, stderr=log,
                start_new_session=True))
        with Client(scheduler_file=str(scheduler_file), timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
            yield client.scheduler.address, scheduler_file
            client.shutdown()  # the scheduler closes the nannies and their workers, then itself
    finally:
        for p in procs:
            try:
                p.wait(timeout=3)
            except subprocess.TimeoutExpired:  # a nanny still restarting a worker: stop its group
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        log.close()


def worker_pids(address) -> dict:
    with Client(address, timeout=30) as client:
        client.wait_for_workers(2, timeout=60)
        return client.run(os.getpid)


@pytest.mark.slow
def test_two_dask_workers_on_127_0_0_1_give_the_same_metric_columns(cluster, local_run, fmu_dir, tmp_path):
    address, _ = cluster
    done = grindfmu("sweep", ROBUSTNESS, "--samples", 16, "--scheduler", address, "--out", tmp_path, "--json",
                    "--quiet", "--fmu-dir", fmu_dir)
    assert done.returncode == 0, done.stderr
    rows = read_results(last_json(done.stdout)["results"])
    assert {r["worker"] for r in rows} <= set(worker_pids(address)) and len({r["worker"] for r in rows}) == 2
    assert_same_columns(rows, read_results(local_run[0] / "results.parquet"))


def _parts(folder: Path) -> int:
    return len(list((folder / "parts").glob("part-*.json"))) if (folder / "parts").exists() else 0


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_costs_a_retry_of_its_batch_and_no_sample_is_missing(cluster, fmu_dir, tmp_path):
    address, _ = cluster
    pids = worker_pids(address)
    out = tmp_path / "S"
    n, size = 24, 2
    sweep = subprocess.Popen([sys.executable, "-m", "grindfmu.build_tools.cli", "sweep", str(ROBUSTNESS),
                              "--samples", str(n),
                              "--batch-size", str(size), "--scheduler", address, "--out", str(out), "--json", "--quiet",
                              "--fmu-dir", str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             cwd=ROOT)
    deadline = time.monotonic() + 120
    while _parts(out) == 0:  # the first batch is in: both workers are busy with the next ones
        assert sweep.poll() is None and time.monotonic() < deadline, sweep.stderr.read() if sweep.poll() else "slow"
        time.sleep(0.01)
    victim_address, victim = next(iter(pids.items()))
    os.kill(victim, signal.SIGKILL)
    parts_at_kill = _parts(out)
    stdout, stderr = sweep.communicate(timeout=180)
    assert sweep.returncode == 0, stderr
    assert parts_at_kill < n // size  # the kill came mid-sweep
    result = last_json(stdout)
    rows = read_results(result["results"])
    assert [r["sample"] for r in rows] == list(range(n))  # none missing
    assert all(r["status"] in ("ok", "failed") for r in rows)
    assert result["ok"] == n  # its batch ran again on another worker (one death is within the retries)
    assert victim_address not in set(worker_pids(address))  # the nanny replaced the killed process


class CrashOnSample(WorkerPlugin):
    """Kills the worker process whenever it starts the batch holding one sample (as a crashing FMU would)."""

    name = "crash-on-sample"

    def __init__(self, sample: int):
        self.sample = sample

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and isinstance(key, str) and "-samples-" in key:
            first, last = map(int, key.rsplit("-samples-", 1)[1].split("-"))
            if first <= self.sample <= last:
                os._exit(1)


@pytest.mark.slow
def test_a_batch_that_kills_every_worker_it_runs_on_is_marked_failed_with_the_reason(cluster, fmu_dir, tmp_path):
    address, _ = cluster
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with Client(address, timeout=30) as client:
        client.wait_for_workers(2, timeout=60)
        client.register_plugin(CrashOnSample(5))
        try:
            done = grindfmu("sweep", ROBUSTNESS, "--samples", 12, "--batch-size", 2, "--scheduler", address, "--out",
                            tmp_path, "--json", "--quiet", "--stop", 0.5, "--fmu-dir", fmu_dir)
        finally:
            client.unregister_worker_plugin(CrashOnSample.name)
    assert done.returncode == 0, done.stderr
    result = last_json(done.stdout)
    rows = read_results(result["results"])
    assert [r["sample"] for r in rows] == list(range(12))
    failed = {r["sample"]: r["error"] for r in rows if r["status"] == "failed"}
    assert set(failed) == {4, 5}  # the batch of samples 4-5, no other
    assert all("KilledWorker" in e and "2 different workers" in e for e in failed.values())
    assert all(math.isnan(rows[i]["pressure_overshoot_pct"]) for i in failed)
    assert result["failed"] == 2 and result["ok"] == 10
    text = (tmp_path / "summary.md").read_text()
    assert "## Failed samples" in text and "KilledWorker" in text


@pytest.mark.parametrize("content, message", [
    ('[parameters]\n"plant.spool" = { distribution = "uniform", tolerance = 0.1 }\n',
     "unknown parameter 'plant.spool'"),
    ('[parameters]\nm_l = { distribution = "uniform", tolerance = 0.1 }\n', "write controller.m_l or plant.m_l"),
    ('[parameters]\n"plant.area" = { distribution = "uniform", low = -1e-4, high = 4e-4 }\n',
     "low = -0.0001 is below the parameter's minimum 1e-09"),
    ('[parameters]\n"controller.u_max" = { distribution = "grid", values = [8.0, 12.0] }\n',
     "value = 12 is above the parameter's maximum 10"),
    ('samples = -4\n[parameters]\nkp = { distribution = "normal", std = 0.5 }\n', "samples = -4 must be a positive"),
    ('metrics = ["overshoot"]\n[parameters]\nkp = { distribution = "normal", std = 0.5 }\n',
     "unknown metric 'overshoot'"),
    ('[parameters]\nkp = { distribution = "normal", mean = 3.0 }\n', "normal needs std"),
])
def test_a_bad_sweep_file_is_refused_in_one_line_with_exit_2_before_any_work(tmp_path, capsys, content, message):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    out = tmp_path / "S"
    assert main(["sweep", str(path), "--out", str(out), "--engine", "python"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and str(path) in err[0]
    assert not out.exists()


def test_a_negative_samples_option_is_refused_in_one_line_with_exit_2(tmp_path, capsys):
    assert main(["sweep", str(ROBUSTNESS), "--samples", "-3", "--out", str(tmp_path / "S")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "argument --samples: -3 must be a positive integer" in err[0]
    assert not (tmp_path / "S").exists()


# ------------------------------------------------------------------------------------ samples

def sweep_of(parameters: str, head: str = "", run: str = 'case = "step"'):
    return parse_sweep(tomllib.loads(f"{head}\n[run]\n{run}\n[parameters]\n{parameters}"), "test")


def test_samples_depend_only_on_the_seed_and_their_index_not_on_n_or_the_other_parameters():
    one = sweep_of('"plant.area" = { distribution = "uniform", tolerance = 0.2 }', "samples = 10\nseed = 7")
    two = sweep_of('"plant.area" = { distribution = "uniform", tolerance = 0.2 }\n'
                   'kp = { distribution = "lognormal", sigma = 0.3 }', "samples = 50\nseed = 7")
    assert [v for _, v in one.draw_all()] == [{"plant.area": v["plant.area"]} for _, v in two.draw_all()[:10]]
    other = one.replace(seed=8).draw_all()
    assert all(a != b for (_, a), (_, b) in zip(one.draw_all(), other))


def test_each_distribution_draws_within_its_bounds_with_its_declared_law():
    n = 4000
    sweep = sweep_of('"plant.area" = { distribution = "uniform", tolerance = 0.2 }\n'
                     '"plant.m_l" = { distribution = "normal", mean = 0.2, std = 0.5 }\n'
                     'kp = { distribution = "lognormal", median = 3.0, sigma = 0.4 }\n'
                     'tracker = { distribution = "list", values = ["pid", "pd"] }', f"samples = {n}")
    drawn = [v for _, v in sweep.draw_all()]
    area = np.array([v["plant.area"] for v in drawn])
    assert area.min() >= 3.5e-4 * 0.8 and area.max() <= 3.5e-4 * 1.2
    assert abs(area.mean() - 3.5e-4) < 4 * (0.4 * 3.5e-4 / math.sqrt(12)) / math.sqrt(n)
    m_l = np.array([v["plant.m_l"] for v in drawn])  # truncated at the parameter's minimum, 0 kg
    assert m_l.min() >= 0.0
    law = truncnorm((0.0 - 0.2) / 0.5, np.inf, loc=0.2, scale=0.5)
    assert abs(m_l.mean() - law.mean()) < 4 * law.std() / math.sqrt(n)
    kp = np.array([v["controller.kp"] for v in drawn])
    assert abs(np.median(np.log(kp)) - math.log(3.0)) < 4 * 0.4 * 1.26 / math.sqrt(n)
    assert abs(np.std(np.log(kp)) - 0.4) < 0.02
    trackers = [v["controller.tracker"] for v in drawn]
    assert set(trackers) == {1, 2} and abs(trackers.count(1) / n - 0.5) < 4 * 0.5 / math.sqrt(n)


def test_a_grid_is_full_factorial_with_the_first_axis_slowest_and_draws_per_point():
    sweep = sweep_of('lambda = { distribution = "grid", values = [0.01, 0.03] }\n'
                     'kp = { distribution = "grid", low = 1.0, high = 9.0, num = 3, scale = "log" }\n'
                     '"plant.f_0" = { distribution = "uniform", low = 50.0, high = 70.0 }', "samples = 2")
    drawn = [v for _, v in sweep.draw_all()]
    assert sweep.total == 12
    assert [(v["controller.lambda"], v["controller.kp"]) for v in drawn[:6]] == [
        (0.01, 1.0), (0.01, 3.0), (0.01, 9.0), (0.03, 1.0), (0.03, 3.0), (0.03, 9.0)]
    assert [v["controller.kp"] for v in drawn[6:]] == [v["controller.kp"] for v in drawn[:6]]  # second replicate
    assert len({v["plant.f_0"] for v in drawn}) == 12


def test_the_json_form_of_a_sweep_file_reads_like_the_toml(tmp_path):
    path = tmp_path / "gain_map.json"
    path.write_text(json.dumps(tomllib.loads(GAIN_MAP.read_text())))
    a, b = read_sweep(path), read_sweep(GAIN_MAP)
    assert a.definition() == b.definition() and a.draw_all() == b.draw_all() and a.limits == b.limits


# ------------------------------------------------------------------------------------ runs

def test_a_failing_sample_is_a_row_with_its_error_and_the_next_sample_gets_fresh_fmus(fmu_dir, tmp_path):
    # T = 2 ms at a 1 ms step: the controller FMU refuses the step mid-run
    sweep = sweep_of('T = { distribution = "grid", values = [0.001, 0.002, 0.001] }\n'
                     '"plant.u_min" = { distribution = "grid", values = [0.0, 10.0] }', "",
                     'case = "step"\nstop = 0.2')
    outcome = run_sweep(sweep, tmp_path, scheduler="synchronous", fmu_dir=fmu_dir, progress=False)
    rows = outcome.rows
    assert [r["status"] for r in rows] == ["ok", "failed", "failed", "failed", "ok", "failed"]
    assert "refused" in rows[2]["error"] and "controller" in rows[2]["error"]
    assert "u_min = 10.0 must be below u_max = 10.0" in rows[1]["error"]
    assert rows[4]["rise_time_s"] == rows[0]["rise_time_s"]  # after a failure, the same result as the first
    assert outcome.failed == 4 and outcome.ok == 2


def test_the_c_twins_and_the_python_engine_give_the_metrics_of_the_python_fmus(fmu_dir, tmp_path):
    sweep = read_sweep(ROBUSTNESS).replace(samples=3, stop=0.3)
    tables = [run_sweep(sweep, tmp_path / f"{engine}-{runtime}", engine=engine, runtime=runtime,
                        scheduler="synchronous", fmu_dir=fmu_dir if runtime == "python" else None, progress=False).rows
              for engine, runtime in (("fmu", "python"), ("fmu", "c"), ("python", "python"))]
    assert tables[0][0]["rise_time_s"] > 0
    for other in tables[1:]:
        assert_same_columns(tables[0], other)


def test_reset_between_samples_of_a_batch_gives_the_results_of_fresh_instances(fmus):
    sweep = read_sweep(ROBUSTNESS).replace(samples=3, stop=0.6)  # past the 0.5 s the RMS errors skip
    spec = run_spec(sweep, "fmu")
    data = {m: p.read_bytes() for m, p in fmus.items()}
    batch = sweep.draw_all()
    with BatchRunner(spec, data) as runner:
        together = [runner.run(v) for _, v in batch]
    alone = []
    for _, v in batch:
        with BatchRunner(spec, data) as runner:
            alone.append(runner.run(v))
    def same(rows):  # NaN (a settling time the short run does not reach) compares unequal to itself
        return [{k: None if v != v else v for k, v in r.items()} for r in rows]
    assert same(together) == same(alone) and together[0] != together[1]


def test_resume_runs_only_the_missing_samples_and_refuses_another_sweep_in_the_folder(tmp_path):
    sweep = read_sweep(ROBUSTNESS).replace(stop=0.2)
    first = run_sweep(sweep.replace(samples=4), tmp_path, engine="python", scheduler="synchronous",
                      progress=False)
    second = run_sweep(sweep.replace(samples=8), tmp_path, engine="python", scheduler="synchronous",
                       progress=False)
    assert (first.ran, second.ran, second.samples) == (4, 4, 8)
    assert json.dumps(second.rows[:4]) == json.dumps(first.rows)  # the first four did not run again (same wall times)
    other_seed = run_sweep(sweep.replace(samples=2, seed=99), tmp_path, engine="python", scheduler="synchronous",
                           progress=False)
    assert other_seed.ran == 2 and {r["seed"] for r in other_seed.rows} == {99}  # keyed by index and seed
    with pytest.raises(ValueError, match="holds results of another sweep"):
        run_sweep(sweep.replace(samples=2, stop=0.3), tmp_path, engine="python", scheduler="synchronous",
                  progress=False)


def test_without_pyarrow_the_table_is_csv_with_the_same_rows(tmp_path, monkeypatch):
    sweep = read_sweep(ROBUSTNESS).replace(samples=3, stop=0.2)
    parquet = run_sweep(sweep, tmp_path / "p", engine="python", scheduler="synchronous", progress=False)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)  # import pyarrow.parquet now fails
    csv = run_sweep(sweep, tmp_path / "c", engine="python", scheduler="synchronous", progress=False)
    assert csv.results.name == "results.csv" and csv.results.read_text().startswith("sample,seed,plant.area,")
    assert_same_columns(read_results(csv.results), parquet.rows)


def test_the_summary_counts_the_table_against_the_limits(tmp_path):
    sweep = read_sweep(ROBUSTNESS).replace(samples=12, stop=0.5)
    outcome = write_report(sweep, run_sweep(sweep, tmp_path, engine="python", scheduler="synchronous",
                                            progress=False), tmp_path, engine="python", runtime="python")
    assert outcome.summary == tmp_path / "summary.md" and outcome.plots
    rows = outcome.rows
    lo, hi = sweep.limits["steady_state_force_error_N"]
    within = sum(lo <= r["steady_state_force_error_N"] <= hi for r in rows)
    assert 0 < within < 12  # the planner's nominal preload misses +-5 N on some cylinders
    rates = dict((m, k) for m, _, k, _ in pass_rates(sweep, rows))
    assert rates["steady_state_force_error_N"] == within
    text = (tmp_path / "summary.md").read_text()
    assert f"| steady_state_force_error_N | -5 … 5 | {within} / 12 |" in text
    median = float(np.percentile([r["rise_time_s"] for r in rows], 50))
    assert "| rise_time_s | 12 | " in text and f"{median:.4g}" in text
    assert "## Worst samples" in text and "## Rank correlations" in text


@pytest.mark.slow
def test_the_shipped_studies_run_as_a_section_of_the_experiments_report(tmp_path):
    text = studies_section(tmp_path, engine="python", stop=0.3)
    assert "### Robustness of the default PSMC" in text and "### Gain map" in text
    assert "examples/sweep_robustness.toml`: 16 samples" in text and "examples/sweep_gain_map.toml`: 16 samples" in text
    assert text.count("| metric | limit | pass | rate |") == 2
    for study, plots in (("robustness", ("histograms", "scatter", "tornado")),
                         ("gain_map", ("histograms", "scatter", "tornado", "grid_map"))):
        for plot in plots:
            assert f"](sweeps/{study}/{plot}.png)" in text
            assert (tmp_path / "sweeps" / study / f"{plot}.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_the_sweep_benchmark_reports_every_configuration(fmu_dir):
    from grindfmu.build_tools.bench.sweep import format_sweep_benchmark, sweep_benchmark
    result = sweep_benchmark(fmu_dir, samples=2, stop_time=0.1, max_workers=1, repeats=1)
    for runtime in ("python", "c"):
        for key in ("bare_fresh", "bare_reset", "sync", "local1"):
            assert result[f"{runtime}_{key}_per_s"] > 0
        assert result[f"{runtime}_overhead_local1_ms"] == pytest.approx(
            result[f"{runtime}_local1_ms"] - result[f"{runtime}_bare_reset_ms"])
    assert "LocalCluster, 1 worker" in format_sweep_benchmark(result)


EXAMPLE_FILES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("sweep_*.toml"))


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.name)
def test_the_shipped_sweep_files_comments_list_every_case_and_tracker_and_state_the_fmu_s_defaults(path):
    """The comment of each [run] key lists every choice the code has, and the default it states is the FMU's."""
    from grindfmu.build_tools.experiments.cases import CASES
    from grindfmu.build_tools.experiments.run import PLANNERS
    from grindfmu.fmu_src.controller.trackers import TRACKERS
    from grindfmu.fmu_src.registry import MODELS
    starts = MODELS["controller"].start_values()
    lines = {m.group(1): m.group(2) for m in re.finditer(r"^(cases?|tracker|planner|paper) *=.*#(.*)$",
                                                         path.read_text(), re.M)}
    assert set(lines) >= {"tracker", "planner", "paper"} and ("case" in lines or "cases" in lines)
    case_comment = lines.get("case", lines.get("cases"))
    assert all(re.search(rf"\b{c}\b", case_comment) for c in CASES), case_comment
    assert all(re.search(rf"\b{t}\b", lines["tracker"]) for t in TRACKERS), lines["tracker"]
    assert f"start value, {TRACKERS[starts['tracker']]})" in lines["tracker"]
    assert all(p in lines["planner"] for p in PLANNERS)
    shipped = next(k for k, v in PLANNERS.items() if v == starts["planner_model"])
    assert f"start value, {shipped})" in lines["planner"]
    assert f"start value, {str(starts['paper_configuration']).lower()})" in lines["paper"]
    read_sweep(path)  # and the file is valid
