"""Experiment 1 in the report: its commands run as written, and Table 1's ordering holds on generated cylinders."""
import shlex

import pytest

from grindfmu.build_tools.cli import main
from grindfmu.build_tools.report.identification_report import experiment1_commands, identification_section
from grindfmu.fmu_src.controller.hysteresis import load_model

#: The robustness run of the suite: 5 generated cylinders x 3 training seeds, held-out cases never fitted.
#: Smaller than the report's (20 s of training instead of 30 s, one 10 s period of the multisine), so it
#: runs in about a minute and a half; its runs scatter more, so the dRNN-PI may exceed the RBF-PI by
#: TOLERANCE in a run (at this size the development runs, variants 100-104, reached 1.032). The report's
#: full-size table, `grindfmu experiments`, checks issue 12's 2 %.
SMALL = {"train": 20.0, "multisine": 10.0}
TOLERANCE = 1.05


@pytest.mark.slow
def test_experiment1_commands_run_as_written_in_an_empty_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    commands = experiment1_commands(seed=0)
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "grindfmu"
        assert main(argv[1:]) == 0, command
    for name in ("train.csv", "chirp.csv", "multisine.csv"):
        assert (tmp_path / name).stat().st_size > 100_000
    for kind in ("pi", "rbf-pi", "drnn-pi"):
        assert load_model(tmp_path / f"{kind}.json").to_dict()["model"] == kind
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == [
        "chirp_drnn-pi.png", "multisine_drnn-pi.png", "train_drnn-pi.png"]


@pytest.mark.slow
def test_table1_ordering_holds_on_5_generated_cylinders_x_3_training_seeds(tmp_path):
    text = identification_section(tmp_path, variants=range(5), seeds=range(3), durations=SMALL, progress=False)
    rows = [line for line in text.splitlines() if line.startswith("| ") and line.count("/") == 4]
    runs = []
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        if len(cells) == 4 and cells[0].isdigit():
            runs.append([[float(x) for x in cell.split("/")] for cell in cells[2:]])
    assert len(runs) == 15
    ratios = {0: [], 1: []}
    for case_rmse in runs:
        for case, (drnn, rbf, pi) in enumerate(case_rmse):
            assert rbf <= pi  # the rate-dependent baseline beats the PI
            assert drnn <= TOLERANCE * rbf  # the dRNN-PI is at worst level with it
            assert drnn <= 0.5 * pi
            ratios[case].append(drnn / rbf)
    for case in (0, 1):
        assert sum(ratios[case]) / 15 < 1.0  # and below it on average, on both cases
    # the section: Table 1 beside the paper, the robustness table, the commands and the figures
    assert "0.2420 / 0.1199 / 0.1045" in text and "0.1420 / 0.0919 / 0.0385" in text
    assert text.count("| yes |") + text.count("| no |") == 4
    assert "5 generated variants × 3 training seeds" in text and "| RBF-PI, Case 2: multisine |" in text
    for command in experiment1_commands(seed=0):
        assert command in text
    for figure in ("fig3_bench_loops.png", "fig6_case1.png", "fig7_case2.png"):
        assert (tmp_path / figure).read_bytes()[:4] == b"\x89PNG"
