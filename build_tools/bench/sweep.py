"""Benchmark of ``grindfmu sweep``: samples per second serially and on a LocalCluster, and the cost of the machinery.

The samples are those of the shipped robustness study (``examples/sweep_robustness.toml``,
the 40 N step over +-20 % plant tolerances). For the Python-backed FMUs and for the
C twins it measures, per sample:

* **bare, fresh FMUs**: a new :class:`~build_tools.cosim.engines.FmuEngine` per sample,
  extracting and instantiating both FMUs each time, and its metrics: what ``grindfmu run``
  does without the files;
* **bare, reset**: one FMU engine for all samples, ``fmi2Reset`` between them: the
  simulation cost a sweep cannot avoid;
* **sweep, synchronous** and **sweep, LocalCluster** with 1 .. cores workers: the run
  phase of :func:`build_tools.sweep.run.run_sweep` (cluster start-up reported apart).

The overhead of the sweep machinery per sample is the sweep's time per sample minus
the reset loop's: task dispatch, batching, rows, the incremental writes, and each
batch's FMU extraction. On a machine with few cores this, not scaling, is what can
be measured. Nothing here is a test: it prints numbers.
"""
from __future__ import annotations

import contextlib
import importlib
import os
import statistics
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

from grindfmu.build_tools.cosim.engines import FmuEngine
from grindfmu.build_tools.errors import BuildError
from grindfmu.build_tools.experiments.cases import CASES
from grindfmu.build_tools.experiments.metrics import tracking_metrics
from grindfmu.build_tools.export.fmus import fmus_for
from grindfmu.build_tools.report.sweep_report import EXAMPLES
from grindfmu.build_tools.sweep.file import read_sweep
from grindfmu.build_tools.sweep.run import dask_client, run_spec, run_sweep, start_values

RUNTIMES = {"python": "Python FMUs", "c": "C twins"}


def _bare(paths, spec, samples, case, stop, *, reuse: bool) -> float:
    """Wall time of running ``samples`` one after another without the sweep machinery [s]."""
    t0 = time.perf_counter()
    engine = FmuEngine(paths, step=spec.step)
    try:
        for _, values in samples:
            series = engine.simulate(case.signals, stop, start_values(spec, values))
            tracking_metrics(series, is_step=case.is_step, disturbances=case.disturbances)
            if not reuse:
                engine.close()  # the next sample extracts and instantiates the FMUs again
    finally:
        engine.close()
    return time.perf_counter() - t0


def _warm_up() -> None:
    importlib.import_module("grindfmu.build_tools.sweep.run")  # fmpy, numpy and the models come with it


def sweep_benchmark(fmu_dir: str | Path | None = None, *, samples: int = 32, stop_time: float = 2.0,
                    max_workers: int | None = None, repeats: int = 3, progress: bool = False) -> dict:
    """Measure the sweep against bare runs, for each runtime: the median of ``repeats`` interleaved runs.

    The LocalClusters of every size are started once per runtime (their start-up is
    reported apart) and stay up while the configurations take turns, so a load that
    comes and goes on a shared machine shifts them alike.

    Returns
    -------
    dict
        ``samples``, ``stop_time_s``, ``cores``, ``workers`` (the LocalCluster sizes),
        ``repeats``, and per runtime ``R`` (``python``, ``c``): ``R_bare_fresh_ms``,
        ``R_bare_reset_ms``, ``R_sync_ms``, ``R_local<w>_ms`` [ms per sample], the same as
        ``..._per_s`` [samples per second], ``R_local<w>_startup_s`` (starting the cluster
        and importing grindfmu on its workers), and ``R_overhead_sync_ms`` and
        ``R_overhead_local1_ms`` (sweep minus the reset loop, per sample). Without gcc,
        ``c_missing`` holds the reason instead of the C rows.
    """
    cores = os.cpu_count() or 1
    workers = list(range(1, min(cores, max_workers or cores) + 1))
    sweep = read_sweep(EXAMPLES / "sweep_robustness.toml").replace(samples=samples, stop=stop_time)
    case = CASES[sweep.cases[0]]
    spec = run_spec(sweep, "fmu")
    drawn = sweep.draw_all()
    out: dict = {"samples": samples, "stop_time_s": stop_time, "cores": cores, "workers": workers,
                 "repeats": repeats}
    for runtime in RUNTIMES:
        try:  # fmu_dir holds the Python FMUs; the C twins come from the cache
            built = fmus_for(fmu_dir if runtime == "python" else None, runtime=runtime)
        except BuildError as exc:
            out[f"{runtime}_missing"] = str(exc)
            continue
        paths = built
        _bare(paths, spec, drawn[:1], case, stop_time, reuse=False)  # warm up: imports, first loads
        times: dict[str, list[float]] = {}
        with contextlib.ExitStack() as stack, tempfile.TemporaryDirectory(prefix="grindfmu_bench_sweep_") as tmp:
            clients = {}
            for w in workers:
                t0 = time.perf_counter()
                clients[w] = stack.enter_context(dask_client("local", w, 2))
                clients[w].wait_for_workers(w)
                clients[w].run(_warm_up)  # imports on the workers, as a long sweep amortises them
                out[f"{runtime}_local{w}_startup_s"] = time.perf_counter() - t0
            common = dict(engine="fmu", runtime=runtime, fmu_dir=built[next(iter(built))].parent, progress=False)
            for r in tqdm(range(repeats), desc=f"bench --sweep ({runtime})", unit="round", disable=not progress,
                          leave=False):
                times.setdefault("bare_fresh", []).append(_bare(paths, spec, drawn, case, stop_time, reuse=False))
                times.setdefault("bare_reset", []).append(_bare(paths, spec, drawn, case, stop_time, reuse=True))
                o = run_sweep(sweep, Path(tmp) / f"sync{r}", scheduler="synchronous", **common)
                times.setdefault("sync", []).append(o.run_time_s)
                for w, client in clients.items():
                    o = run_sweep(sweep, Path(tmp) / f"local{w}-{r}", client=client, **common)
                    times.setdefault(f"local{w}", []).append(o.run_time_s)
        for name, values in times.items():
            seconds = statistics.median(values)
            out[f"{runtime}_{name}_ms"] = seconds / samples * 1e3
            out[f"{runtime}_{name}_per_s"] = samples / seconds
        for config in ("sync", "local1"):
            out[f"{runtime}_overhead_{config}_ms"] = out[f"{runtime}_{config}_ms"] - out[f"{runtime}_bare_reset_ms"]
    return out


def format_sweep_benchmark(result: dict) -> str:
    """The benchmark as a table, one column pair per runtime."""
    runtimes = [r for r in RUNTIMES if f"{r}_sync_ms" in result]
    rows = [("bare run, fresh FMUs per sample (as grindfmu run)", "bare_fresh"),
            ("bare run, one instance, fmi2Reset per sample", "bare_reset"),
            ("sweep, synchronous scheduler", "sync")]
    rows += [(f"sweep, LocalCluster, {w} worker{'s' if w > 1 else ''}", f"local{w}") for w in result["workers"]]
    lines = [f"grindfmu sweep: {result['samples']} samples of the robustness study (40 N step, "
             f"{result['stop_time_s']:g} s at 1 ms each), on {result['cores']} cores; "
             f"median of {result['repeats']} interleaved runs",
             f"  {'':<52}" + "".join(f"{RUNTIMES[r]:>24}" for r in runtimes),
             f"  {'':<52}" + "".join(f"{'ms/sample':>12}{'samples/s':>12}" for _ in runtimes)]
    for label, key in rows:
        lines.append(f"  {label:<52}" + "".join(
            f"{result[f'{r}_{key}_ms']:>12.1f}{result[f'{r}_{key}_per_s']:>12.2f}" for r in runtimes))
    for w in result["workers"]:
        lines.append(f"  {f'LocalCluster start-up, {w} worker(s) [s]':<52}" + "".join(
            f"{result[f'{r}_local{w}_startup_s']:>24.2f}" for r in runtimes))
    lines.append("  overhead of the sweep machinery per sample, over the reset loop [ms]")
    for label, key in (("synchronous", "sync"), ("LocalCluster, 1 worker", "local1")):
        lines.append(f"  {'  ' + label:<52}" + "".join(f"{result[f'{r}_overhead_{key}_ms']:>24.1f}"
                                                        for r in runtimes))
    for r in RUNTIMES:
        if f"{r}_missing" in result:
            lines.append(f"  {RUNTIMES[r]} not measured: {result[f'{r}_missing']}")
    return "\n".join(lines)
