"""``grindfmu sweep``: Monte-Carlo and grid studies of the closed loop, distributed with Dask.

The calling process reads and checks the sweep file (:mod:`build_tools.sweep.file`),
draws every sample from the seed, builds the FMUs and sends batches of samples to
Dask workers. A worker writes the FMU bytes it was sent to a temporary folder,
extracts and instantiates both FMUs once per batch, and runs each sample after an
``fmi2Reset`` (:meth:`build_tools.cosim.master.ClosedLoop.reset`), which gives exactly the
results of fresh instances. Each sample returns the metrics of ``grindfmu run
--json``; a sample that raises becomes a row with status ``failed`` and its error.

**Schedulers.** ``local`` (the default) starts a ``LocalCluster`` of worker processes
with one thread each: Python-backed FMUs in one process share one interpreter, so
threads would only queue on its lock. ``synchronous`` runs every batch in this
process with Dask's synchronous scheduler (for a debugger). Any other value is the
address of a running scheduler (``tcp://host:port``).

**Results.** Every finished batch is written at once, atomically, to
``OUT/parts/part-NNNNNN-*.json``. At the end the rows of the requested samples go to one
table, ``OUT/results.parquet`` (with pyarrow) or ``OUT/results.csv``, one row per
sample: ``sample``, ``seed``, the parameters by qualified name, the metrics,
``status``, ``error``, ``worker`` and ``wall_time_s`` (the sample's own run time).
``OUT/sweep.json`` records what was run.

**Resume.** A row is keyed by its sample index and seed. Rerunning the same sweep
into the same folder runs only the samples without a row; a folder that holds
another sweep (other cases, parameters, metrics, engine or model sources) is
refused. ``retry_failed`` runs the failed samples again.

**Lost workers.** A worker that dies (a crashed FMU, a lost node) costs only the
batch it was running: the scheduler gives the batch to another worker, at most
``retries`` more times (``distributed.scheduler.allowed-failures``, which this
module sets on the clusters it starts; a running scheduler takes it from its own
configuration), and then its rows are marked failed with the reason. The clusters
started here also set ``distributed.scheduler.worker-saturation`` to 1, so that a
worker holds only the batch it runs and a death takes no queued batch with it. A
batch whose task itself raises is retried ``retries`` times as well.
"""
from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import importlib
import io
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import dask
from distributed import Client, LocalCluster, as_completed, get_worker
from distributed.diagnostics.plugin import WorkerPlugin
from tqdm import tqdm

from grindfmu.build_tools.cosim.engines import ENGINES, Engine, open_engine
from grindfmu.build_tools.cosim.system import COMPONENTS, CONTROLLER, PLANT
from grindfmu.build_tools.errors import DataError, SimulationError
from grindfmu.build_tools.experiments.cases import CASES
from grindfmu.build_tools.experiments.metrics import tracking_metrics
from grindfmu.build_tools.export.fmus import check_runtime, fmus_for
from grindfmu.build_tools.export.python_fmu import plan_build
from grindfmu.build_tools.files import atomic_path, write_text
from grindfmu.build_tools.sweep.file import TABLE_FORMATS, Sweep

MANIFEST = "sweep.json"
PARTS = "parts"
#: columns of every row besides the parameters and the metrics
HEAD, TAIL = ("sample", "seed"), ("status", "error", "worker", "wall_time_s")


@dataclass(frozen=True)
class RunSpec:
    """What a worker needs to run a sample, besides its parameter values (picklable).

    Attributes
    ----------
    cases : tuple of str
        Case names; each sample runs them in order.
    stop : float or None
        Simulated time [s]; each case's own if None.
    step : float
        Communication step [s].
    engine : str
        ``fmu`` (co-simulate FMUs with fmpy) or ``python`` (the plain-Python loop).
    controller_values : tuple of (str, value)
        Controller start values every sample gets: tracker, period, planner, trim.
    metrics : tuple of str
        Metric columns to return.
    """

    cases: tuple[str, ...]
    stop: float | None
    step: float
    engine: str
    controller_values: tuple
    metrics: tuple[str, ...]

    def column(self, case: str, key: str) -> str:
        return f"{case}.{key}" if len(self.cases) > 1 else key


def run_spec(sweep: Sweep, engine: str) -> RunSpec:
    """The :class:`RunSpec` of a sweep."""
    values = {**sweep.controller_values(), "T": sweep.step}
    return RunSpec(sweep.cases, sweep.stop, sweep.step, engine, tuple(values.items()), sweep.metrics)


def start_values(spec: RunSpec, values: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Start values by component: the run's controller values, then the sample's by qualified name."""
    out = {CONTROLLER: dict(spec.controller_values), PLANT: {}}
    for name, value in values.items():
        component, variable = name.split(".", 1)
        out[component][variable] = value
    return out


def one_line(exc: BaseException) -> str:
    """An exception as one line: its type and its message with the whitespace collapsed."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class BatchRunner:
    """Runs the samples of one batch on one engine, the FMUs extracted and instantiated once.

    Parameters
    ----------
    spec : RunSpec
        The run settings.
    fmus : mapping, optional
        Component name -> FMU bytes, for the ``fmu`` engine.
    """

    def __init__(self, spec: RunSpec, fmus: Mapping[str, bytes] | None = None):
        self.spec = spec
        self.fmus = fmus
        self.engine: Engine | None = None
        self.tmp: Path | None = None

    def __enter__(self) -> BatchRunner:
        paths = None
        if self.spec.engine == "fmu":
            if not self.fmus:
                raise SimulationError("the fmu engine needs the FMUs")
            self.tmp = Path(tempfile.mkdtemp(prefix="grindfmu_sweep_"))
            paths = {}
            for component, model in COMPONENTS.items():
                paths[component] = self.tmp / f"{model}.fmu"
                paths[component].write_bytes(self.fmus[component])
        self.engine = open_engine(self.spec.engine, step=self.spec.step, fmus=paths)
        return self

    def __exit__(self, *exc) -> None:
        if self.engine is not None:
            with contextlib.suppress(Exception):
                self.engine.close()
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def run(self, values: Mapping[str, Any]) -> dict[str, float]:
        """The metrics of one sample: every case run with the sample's parameter values."""
        start = start_values(self.spec, values)
        out = {}
        for name in self.spec.cases:
            case = CASES[name]
            stop = case.stop_time if self.spec.stop is None else self.spec.stop
            series = self.engine.simulate(case.signals, stop, start)
            metrics = tracking_metrics(series, is_step=case.is_step, disturbances=case.disturbances)
            out.update({self.spec.column(name, k): v for k, v in metrics.items()})
        return {m: out[m] for m in self.spec.metrics}


def worker_name() -> str:
    """The Dask worker's address, or ``local:<pid>`` outside a worker."""
    try:
        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def run_batch(spec: RunSpec, fmus: Mapping[str, bytes] | str | None, batch: Sequence[tuple[int, dict]],
              seed: int) -> list[dict]:
    """Run a batch of samples on one worker; one row per sample (the Dask task).

    ``fmus`` is component name -> FMU bytes, or the name of the :class:`FMUFiles` plugin
    that holds them on the worker.
    """
    if isinstance(fmus, str):
        fmus = get_worker().plugins[fmus].fmus
    worker = worker_name()
    rows = []
    with BatchRunner(spec, fmus) as runner:
        for index, values in batch:
            t0 = time.perf_counter()
            try:
                metrics, status, error = runner.run(values), "ok", ""
            except Exception as exc:  # a failed sample is a row, never a lost sweep
                metrics, status, error = {}, "failed", one_line(exc)
            rows.append(make_row(index, seed, values, spec.metrics, metrics, status, error, worker,
                                 time.perf_counter() - t0))
    return rows


def make_row(index: int, seed: int, values: Mapping, metric_names: Sequence[str], metrics: Mapping,
             status: str, error: str, worker: str, wall: float) -> dict:
    """One row of the results table."""
    return {"sample": index, "seed": seed, **values, **{m: float(metrics.get(m, math.nan)) for m in metric_names},
            "status": status, "error": error, "worker": worker, "wall_time_s": wall}


# ------------------------------------------------------------------------------------ the client side

def model_digests(fmus: dict[str, bytes] | None) -> dict[str, str]:
    """What decides the results besides the sweep: each FMU's bytes (deterministic zips), or, for
    the plain-Python engine, the models' sources (the digest of a Python FMU build of them)."""
    if fmus is not None:
        return {c: hashlib.sha256(data).hexdigest()[:16] for c, data in sorted(fmus.items())}
    return {c: plan_build(c).digest for c in COMPONENTS}


def fmu_bytes(runtime: str, fmu_dir: str | Path | None) -> dict[str, bytes]:
    """The FMUs as bytes to send to the workers: the prebuilt ones of ``fmu_dir``, or the cache's."""
    return {c: Path(path).read_bytes() for c, path in fmus_for(fmu_dir, runtime=runtime).items()}


class ResultStore:
    """The rows of a sweep folder: a manifest, one atomically written JSON part per finished batch."""

    def __init__(self, out_dir: str | Path, manifest: dict):
        self.dir = Path(out_dir)
        self.parts = self.dir / PARTS
        path = self.dir / MANIFEST
        if path.exists():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise DataError(f"{path}: unreadable ({exc}); delete the folder or choose another --out") from None
            if old.get("digest") != manifest["digest"]:
                raise DataError(f"{self.dir} holds results of another sweep ({old.get('name')!r}, other cases, "
                                "parameters, metrics, engine or model sources); choose another --out or delete it")
        write_text(path, json.dumps(manifest, indent=2, default=str) + "\n")
        self.rows: dict[tuple[int, int], dict] = {}
        self.next_part = 1
        self.token = uuid.uuid4().hex[:8]
        for part in sorted(self.parts.glob("part-*.json")) if self.parts.exists() else ():
            try:
                data = json.loads(part.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise DataError(f"{part}: unreadable ({exc}); delete it to run its samples again") from None
            for row in data["rows"]:
                self.rows[(row["sample"], row["seed"])] = row
            self.next_part = max(self.next_part, int(part.stem.split("-")[1]) + 1)

    def done(self, index: int, seed: int, *, retry_failed: bool = False) -> bool:
        row = self.rows.get((index, seed))
        return row is not None and not (retry_failed and row["status"] != "ok")

    def add(self, rows: list[dict]) -> None:
        """Write one batch's rows as a new part, atomically, and keep them."""
        if not rows:
            return
        # numbered in order (a later row of a sample replaces an earlier one when read back), and named
        # apart per process, so that two sweeps writing into one folder never overwrite each other's parts
        name = f"part-{self.next_part:06d}-{self.token}.json"
        write_text(self.parts / name, json.dumps({"rows": rows}) + "\n")
        self.next_part += 1
        for row in rows:
            self.rows[(row["sample"], row["seed"])] = row

    def table(self, sweep: Sweep) -> list[dict]:
        """The rows of the sweep's samples, by sample index."""
        return [self.rows[(i, sweep.seed)] for i in range(sweep.total) if (i, sweep.seed) in self.rows]


def columns(sweep: Sweep) -> list[str]:
    """Column order of the results table."""
    return [*HEAD, *(p.name for p in sweep.parameters), *sweep.metrics, *TAIL]


def has_pyarrow() -> bool:
    """Whether pyarrow (and so Parquet) is importable."""
    try:
        importlib.import_module("pyarrow.parquet")
    except ImportError:
        return False
    return True


def write_table(rows: list[dict], cols: Sequence[str], out_dir: Path, table_format: str = "auto") -> Path:
    """``results.parquet`` (pyarrow) or ``results.csv``, written atomically; returns its path."""
    if table_format not in TABLE_FORMATS:
        raise ValueError(f"unknown table format {table_format!r}; choose one of {', '.join(TABLE_FORMATS)}")
    if table_format == "auto":
        table_format = "parquet" if has_pyarrow() else "csv"
    if table_format == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq
        path = out_dir / "results.parquet"
        table = pa.table({c: [r.get(c) for r in rows] for c in cols})
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return path
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(cols), lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    return write_text(out_dir / "results.csv", buf.getvalue())


def read_results(path: str | Path) -> list[dict]:
    """The rows of a results table (Parquet or CSV), numbers as numbers."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq
        return pq.read_table(path).to_pylist()
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))

    def value(text: str):
        for kind in (int, float):
            try:
                return kind(text)
            except ValueError:
                pass
        return text
    return [{k: v if k in ("status", "error", "worker") else value(v) for k, v in r.items()} for r in rows]


def default_batch_size(n: int, workers: int) -> int:
    """Samples per task: about four tasks per worker, but at least 4 samples (each batch extracts and
    instantiates the FMUs, about one sample's cost) while every worker still gets one, and at most 16
    (a lost worker costs at most 16)."""
    return max(1, min(16, max(math.ceil(n / (4 * workers)), min(4, math.ceil(n / workers)))))


@contextlib.contextmanager
def dask_client(scheduler: str, workers: int, retries: int) -> Iterator:
    """A distributed Client: a LocalCluster of ``workers`` processes with one thread each, or one at an address."""
    if scheduler == "local":
        # a worker holds only the batch it runs, so a dying worker takes no queued batch with it
        with dask.config.set({"distributed.scheduler.allowed-failures": retries,
                              "distributed.scheduler.worker-saturation": 1.0}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
        try:
            with Client(cluster, set_as_default=False) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SimulationError(f"cannot reach the Dask scheduler at {scheduler}: {one_line(exc)}") from None
    with client:
        yield client


@dataclass
class SweepOutcome:
    """What one call of :func:`run_sweep` did (the JSON object of ``grindfmu sweep --json``)."""

    samples: int
    ok: int
    failed: int
    ran: int
    wall_time_s: float
    run_time_s: float
    results: Path
    summary: Path | None = None  #: ``summary.md``, once the report has written it
    plots: list[Path] = field(default_factory=list)
    rows: list[dict] = field(default_factory=list, repr=False)

    @property
    def samples_per_s(self) -> float:
        """Samples run by this call per second of the run phase (after the FMU build and cluster start)."""
        return self.ran / self.run_time_s if self.ran and self.run_time_s > 0 else 0.0

    def to_json(self) -> dict:
        return {"samples": self.samples, "ok": self.ok, "failed": self.failed, "ran": self.ran,
                "wall_time_s": self.wall_time_s, "run_time_s": self.run_time_s,
                "samples_per_s": self.samples_per_s, "results": str(self.results),
                "summary": str(self.summary) if self.summary else None,
                "plots": [str(p) for p in self.plots]}


def run_sweep(sweep: Sweep, out_dir: str | Path, *, engine: str = "fmu", runtime: str = "python",
              scheduler: str = "local", workers: int | None = None, batch_size: int | None = None,
              retries: int = 2, fmu_dir: str | Path | None = None, table_format: str = "auto",
              retry_failed: bool = False, progress: bool = True,
              client=None) -> SweepOutcome:
    """Run the samples of ``sweep`` that ``out_dir`` has no row for, then write the table.

    :func:`build_tools.report.sweep_report.write_report` writes its ``summary.md`` and plots.

    Parameters
    ----------
    sweep : Sweep
        A checked sweep (:func:`build_tools.sweep.file.read_sweep`).
    out_dir : path
        The sweep folder: manifest, parts, table, ``summary.md`` and plots.
    engine : str
        ``fmu`` (the default) or ``python``.
    runtime : str
        ``python`` (Python-backed FMUs) or ``c`` (their C twins); the ``fmu`` engine only.
    scheduler : str
        ``local``, ``synchronous`` or a scheduler address.
    workers : int, optional
        Worker processes of the LocalCluster (default: the machine's cores).
    batch_size : int, optional
        Samples per task (default: :func:`default_batch_size`).
    retries : int
        How often a batch is given to another worker after its worker died or its task raised.
    fmu_dir : path, optional
        Prebuilt FMUs of ``runtime``, run as they are (never rebuilt); default: grindfmu's cache
        (:mod:`build_tools.export.cache`).
    table_format : str
        ``auto`` (Parquet if pyarrow is installed, else CSV), ``parquet`` or ``csv``.
    retry_failed : bool
        Also run the samples whose row says failed.
    progress : bool
        Show a tqdm bar (samples, samples per second) on stderr.
    client : distributed.Client, optional
        Use this client instead of starting or connecting one (the benchmark does).
    """
    t_start = time.perf_counter()
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose {' or '.join(ENGINES)}")
    check_runtime(runtime)
    if engine == "python" and runtime == "c":
        raise ValueError("--runtime c runs the C FMUs, so it needs --engine fmu")
    if not (isinstance(retries, int) and retries >= 0):
        raise ValueError(f"retries = {retries!r} must be a non-negative integer")
    if batch_size is not None and not (isinstance(batch_size, int) and batch_size >= 1):
        raise ValueError(f"batch size {batch_size!r} must be a positive integer")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers = {workers} must be positive")
    out_dir = Path(out_dir)
    spec = run_spec(sweep, engine)
    fmus = fmu_bytes(runtime, fmu_dir) if engine == "fmu" else None
    digest = sweep.digest({"engine": engine, "runtime": runtime if engine == "fmu" else None,
                           "models": model_digests(fmus)})
    store = ResultStore(out_dir, {"name": sweep.name, "digest": digest, "definition": sweep.definition(),
                                         "engine": engine, "runtime": runtime})
    todo = [(i, v) for i, v in sweep.draw_all() if not store.done(i, sweep.seed, retry_failed=retry_failed)]
    run_time = 0.0
    if todo:
        size = batch_size or default_batch_size(len(todo), 1 if scheduler == "synchronous" else workers)
        batches = [todo[k:k + size] for k in range(0, len(todo), size)]
        bar = functools.partial(tqdm, total=len(todo), unit="sample", desc=f"sweep {sweep.name}",
                                disable=not progress, file=sys.stderr, smoothing=0.1)
        if scheduler == "synchronous" and client is None:
            run_time = _run_synchronous(spec, fmus, batches, sweep, store, bar)
        else:
            cluster = contextlib.nullcontext(client) if client is not None else dask_client(scheduler, workers, retries)
            with cluster as c:
                run_time = _distribute(c, spec, fmus, batches, sweep, store, bar, retries)
    rows = store.table(sweep)
    results = write_table(rows, columns(sweep), out_dir, table_format)
    ok = sum(r["status"] == "ok" for r in rows)
    return SweepOutcome(samples=len(rows), ok=ok, failed=len(rows) - ok, ran=len(todo),
                        wall_time_s=time.perf_counter() - t_start, run_time_s=run_time, results=results,
                        rows=rows)


def _run_synchronous(spec: RunSpec, fmus, batches, sweep: Sweep, store: ResultStore, bar) -> float:
    """Run every batch in this process with Dask's synchronous scheduler; returns the run time [s]."""
    t_run = time.perf_counter()
    with bar() as progress:
        for batch in batches:
            rows = dask.delayed(run_batch, pure=False)(spec, fmus, batch, sweep.seed).compute(scheduler="synchronous")
            store.add(rows)
            progress.update(len(rows))
    return time.perf_counter() - t_run


class FMUFiles(WorkerPlugin):
    """The FMU bytes of one sweep, held by every worker, also by those that join or restart later.

    The scheduler keeps a registered plugin and installs it on each worker as it
    connects. So every batch finds the FMUs wherever it runs: no batch is tied to the
    worker that holds them (as a scattered or computed dependency would tie it, for
    locality), and no worker's death loses them.
    """

    def __init__(self, name: str, fmus: Mapping[str, bytes]):
        self.name = name
        self.fmus = dict(fmus)


def _distribute(client, spec: RunSpec, fmus, batches, sweep: Sweep, store: ResultStore, bar, retries: int) -> float:
    """Submit every batch, store each as it finishes (a lost batch as failed rows); returns the run time [s].

    The FMUs go to the workers once, as a :class:`FMUFiles` plugin. A finished batch
    whose result is lost before this process collects it (its worker died) is
    submitted again, at most ``retries`` times.
    """
    t_run = time.perf_counter()
    token = uuid.uuid4().hex[:8]
    plugin = f"grindfmu-fmus-{token}" if fmus else None
    if plugin:
        client.register_plugin(FMUFiles(plugin, fmus))

    def submit(batch, attempt: int):
        key = f"grindfmu-sweep-{token}-r{attempt}-samples-{batch[0][0]}-{batch[-1][0]}"
        return client.submit(run_batch, spec, plugin, batch, sweep.seed, key=key, retries=retries, pure=False)

    try:
        futures = {submit(batch, 0): (batch, 0) for batch in batches}
        pending = as_completed(list(futures), loop=client.loop)
        with bar() as progress:
            for future in pending:
                batch, attempt = futures.pop(future)
                rows = reason = None
                try:
                    rows = future.result()
                except Exception as exc:
                    if future.status != "error" and attempt < retries:  # lost on the way, not failed: again
                        again = submit(batch, attempt + 1)
                        futures[again] = (batch, attempt + 1)
                        pending.add(again)
                        continue
                    reason = f"batch lost: {one_line(exc)}"
                finally:
                    future.release()
                if rows is None:
                    rows = [make_row(i, sweep.seed, v, spec.metrics, {}, "failed", reason, "", math.nan)
                            for i, v in batch]
                store.add(rows)
                progress.update(len(rows))
    finally:
        if plugin:
            with contextlib.suppress(Exception):
                client.unregister_worker_plugin(plugin)
    return time.perf_counter() - t_run
