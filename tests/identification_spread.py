"""Measure how far the fitted figures of Experiment 1 move with the arithmetic: BLAS kernels and numpy's SIMD.

Run from the repository (a developer's tool, not a test)::

    .venv/bin/python tests/identification_spread.py [--variants 0 1] [--seeds 0] [--json spread.json]

Each configuration runs in a child process with its environment set before numpy loads:

* every kernel ``OPENBLAS_CORETYPE`` gives on this machine (:func:`offered_coretypes`: each name of
  :data:`CORETYPES` is tried, and OpenBLAS reports the kernel it runs for it);
* numpy's SIMD dispatch narrowed with ``NPY_DISABLE_CPU_FEATURES`` (:data:`NARROWED`), with the
  OpenBLAS kernel of the same instruction set: what an AVX2 machine and an SSE4 machine run.

The child fits Table 1 on the design cylinder (:func:`~build_tools.identification.table1.table1`, seed 0)
and the robustness runs of ``--variants`` x ``--seeds``
(:func:`~build_tools.report.identification_report.robustness`) and prints every fitted figure: the
RMSEs [bar], the regret ratios and the chosen settings. The parent prints, per figure, the spread
(largest minus smallest) over the configurations, and fails if a chosen setting differs.
``build_tools.identification.table1.FIT_SPREAD_BAR`` is set from the largest RMSE spread this gives
(a run of ``--variants 0 5 --seeds 0 1`` takes about 10 minutes on two idle cores).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

#: OpenBLAS x86-64 kernels to try (DYNAMIC_ARCH names)
CORETYPES = ("Prescott", "Core2", "Penryn", "Dunnington", "Nehalem", "Atom", "Opteron", "Barcelona", "Bobcat",
             "Bulldozer", "Piledriver", "Steamroller", "Excavator", "SandyBridge", "Haswell", "Zen", "SkylakeX",
             "Cooperlake", "SapphireRapids")
#: numpy SIMD levels to narrow to: (label, NPY_DISABLE_CPU_FEATURES, the OpenBLAS kernel of that level)
NARROWED = (("numpy AVX2 (X86_V3)", "X86_V4 AVX512_ICL AVX512_SPR", "Haswell"),
            ("numpy SSE4.2 (X86_V2)", "X86_V3 X86_V4 AVX512_ICL AVX512_SPR", "Nehalem"))


def _probe(coretype: str) -> str | None:
    """The kernel OpenBLAS runs when asked for ``coretype`` (None if the child fails)."""
    code = ("import numpy, threadpoolctl; numpy.ones((64, 64)) @ numpy.ones((64, 64)); "
            "print(' '.join(sorted({str(i.get('architecture')) for i in threadpoolctl.threadpool_info() "
            "if i.get('internal_api') == 'openblas'})))")
    env = {**os.environ, "OPENBLAS_CORETYPE": coretype}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    return out.stdout.strip() if out.returncode == 0 else None


def offered_coretypes() -> list[str]:
    """One request per distinct kernel OpenBLAS runs here: asked for a kernel the CPU cannot run, or for
    one this build has no code of its own for, it runs another, so several names give the same kernel."""
    seen: dict[str, str] = {}
    for c in CORETYPES:
        kernel = _probe(c)
        if kernel and (kernel.lower() not in seen or kernel.lower() == c.lower()):
            seen[kernel.lower()] = c  # the kernel's own name where it has one
    return list(seen.values())


def _child(variants: list[int], seeds: list[int]) -> dict:
    """Every fitted figure of Table 1 and of the robustness runs, flattened to ``name -> value``."""
    import numpy as np
    import threadpoolctl

    from grindfmu.build_tools.identification.table1 import table1
    from grindfmu.build_tools.report.identification_report import robustness
    t1 = table1(seed=0, progress=False)
    figures: dict = {}
    for record, row in t1["rmse"].items():
        for kind, value in row.items():
            figures[f"table1/{record}/{kind}"] = value
    for kind, regret in t1["regret"].items():
        figures[f"table1/regret/{kind}"] = regret["ratio"]
        figures[f"table1/settings/{kind}"] = json.dumps(t1["settings"][kind], sort_keys=True)
    for run in robustness(variants, seeds, progress=False)["runs"]:
        key = f"variant {run['variant']} seed {run['seed']}"
        for case, row in run["rmse"].items():
            for kind, value in row.items():
                figures[f"{key}/{case}/{kind}"] = value
        for kind, ratio in run["regret"].items():
            figures[f"{key}/regret/{kind}"] = ratio
        for kind, settings in run["settings"].items():
            figures[f"{key}/settings/{kind}"] = json.dumps(settings, sort_keys=True)
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as features
    openblas = {str(i.get("filepath", "")).rsplit("/", 1)[-1]: i.get("architecture")
                for i in threadpoolctl.threadpool_info() if i.get("internal_api") == "openblas"}
    return {"figures": {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in figures.items()},
            "openblas": openblas, "numpy_simd": [k for k in ("X86_V3", "X86_V4", "AVX512_ICL") if features.get(k)]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--variants", type=int, nargs="*", default=[0], help="plant variants of the robustness runs")
    parser.add_argument("--seeds", type=int, nargs="*", default=[0], help="training seeds of the robustness runs")
    parser.add_argument("--json", help="write every configuration's figures here")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(_child(args.variants, args.seeds)))
        return 0
    configs = [("default", {})] + [(f"OPENBLAS_CORETYPE={c}", {"OPENBLAS_CORETYPE": c}) for c in offered_coretypes()]
    configs += [(f"{label} + OPENBLAS_CORETYPE={core}", {"NPY_DISABLE_CPU_FEATURES": features,
                                                         "OPENBLAS_CORETYPE": core})
                for label, features, core in NARROWED]
    results = {}
    for name, env in configs:
        print(f"running: {name}", flush=True)
        argv = [sys.executable, __file__, "--child", "--variants", *map(str, args.variants),
                "--seeds", *map(str, args.seeds)]
        out = subprocess.run(argv, env={**os.environ, **env, "MPLBACKEND": "Agg"}, capture_output=True, text=True)
        if out.returncode != 0:
            print(f"  failed: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.returncode}")
            continue
        results[name] = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"  openblas {results[name]['openblas']}, numpy SIMD {results[name]['numpy_simd']}", flush=True)
    names = list(results)
    figures = results[names[0]]["figures"]
    worst = {"rmse": 0.0, "regret": 0.0}
    differ = []
    print(f"\n{'figure':<44} {'smallest':>12} {'largest':>12} {'spread':>10}")
    for key, first in figures.items():
        values = [results[n]["figures"].get(key) for n in names]
        if isinstance(first, str):
            if len(set(values)) > 1:
                differ.append(key)
            continue
        lo, hi = min(values), max(values)
        kind = "regret" if "/regret/" in key else "rmse"
        worst[kind] = max(worst[kind], hi - lo)
        print(f"{key:<44} {lo:>12.9f} {hi:>12.9f} {hi - lo:>10.2e}")
    print(f"\n{len(names)} configurations: {', '.join(names)}")
    print(f"largest spread of an RMSE: {worst['rmse']:.2e} bar; of a regret ratio: {worst['regret']:.2e}")
    if differ:
        print("chosen settings differ between configurations: " + ", ".join(differ))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=1)
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
