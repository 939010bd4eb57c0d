"""Bad input on every command: exit code 2 and one line on stderr naming the fault, never a traceback."""
import json
import shutil
import zipfile

import pytest

from grindfmu.build_tools.cli import build_parser, main


def rewritten(fmu, target, change):
    """A copy of an FMU with ``change(name, data) -> data`` applied to each member."""
    with zipfile.ZipFile(fmu) as z, zipfile.ZipFile(target, "w") as out:
        for name in z.namelist():
            out.writestr(name, change(name, z.read(name)))
    return target


@pytest.fixture(scope="module")
def files(tmp_path_factory, fmus):
    d = tmp_path_factory.mktemp("bad")
    (d / "bad.fmu").write_text("not a zip")
    (d / "array.json").write_text("[1, 2, 3]")
    # a model description the FMI schema refuses, and a controller FMU whose binary is junk
    rewritten(fmus["controller"], d / "schema.fmu", lambda name, data: data.replace(
        b'fmiVersion="2.0"', b'fmiVersion="2.0" colour="blue"') if name == "modelDescription.xml" else data)
    (d / "junk").mkdir()
    rewritten(fmus["controller"], d / "junk" / "GrindingController.fmu",
              lambda name, data: b"\x00junk" * 100 if name.startswith("binaries/") else data)
    shutil.copyfile(fmus["plant"], d / "junk" / "PneumaticPlant.fmu")
    (d / "empty").mkdir()
    (d / "typo.csv").write_text("time,force_ref,forse\n0,0,0\n1,40,0\n")
    (d / "notes.json").write_text('{"kind": "a shopping list"}')
    (d / "plant.json").write_text('{"area": -1}')
    (d / "sweep.toml").write_text('samples = 2\n[parameters]\n"plant.spool" = { distribution = "uniform" }\n')
    return d


#: (arguments, a fragment the message must contain); {d} is the folder of the files above
BAD = [
    ("run --stop inf", "--stop: inf must be a positive finite number"),
    ("run --stop nan", "--stop: nan must be a positive finite number"),
    ("run --stop 0", "must be a positive finite number"),
    ("run --stop 0.005", "shorter than 10 controller periods"),
    ("run --step 1000", "step 1000 s is longer than the run"),
    ("run --step 0.0015", "not a positive multiple of the controller period T = 0.001 s"),
    ("run --set T=0.002 --step 0.001", "not a positive multiple of the controller period T = 0.002 s"),
    ("run --step 1e-9", "not a positive multiple"),
    ("run --case nope", "invalid choice: 'nope'"),
    ("run --tracker fancy", "invalid choice: 'fancy'"),
    ("run --engine java", "invalid choice: 'java'"),
    ("run --fmi-version 4", "invalid choice: 4"),
    ("run --set kp=-1", "kp = -1 is below the parameter's minimum 0"),
    ("run --set kp", "expected NAME=VALUE"),
    ("run --set kp=fast", "value 'fast' is not a number"),
    ("run --set nope=1", "unknown parameter 'nope'"),
    ("run --set m_l=2", "write controller.m_l or plant.m_l"),
    ("run --set T=2ms", "is in 'ms', but T is declared in 's'"),
    ("run --set tracker=fancy", "'fancy' is not one of psmc, pid, pd, classic_psmc"),
    ("run --set tracker=pid", "choose the tracker with --tracker"),
    ("run --set planner_model=x.json", "choose the planner with --planner"),
    ("run --set plant.sensor_noise=3", "is not one of"),
    ("run --planner nope", "unknown planner 'nope'"),
    ("run --planner {d}/notes.json", "notes.json"),
    ("run --planner {d}/array.json", "array.json: hysteresis model must be a JSON object, got an array"),
    ("run --set paper_configuration=true", "choose the paper's configuration with --paper"),
    ("run --fmu-dir {d}/junk --stop 0.05", "cannot load the binary of GrindingController.fmu: "),
    ("run --input {d}/missing.csv", "missing.csv"),
    ("run --input {d}/typo.csv", "unknown column 'forse'"),
    ("run --fmu-dir {d}/empty", "no GrindingController.fmu there"),
    ("run --plant-params {d}/missing.json", "missing.json"),
    ("run --plant-params {d}/plant.json", "area"),
    ("experiments --step 0", "--step: 0 must be a positive finite number"),
    ("experiments --variants 0", "--variants: 0 must be a positive integer"),
    ("experiments --step 0.0015 --out {d}/exp", "not a positive multiple"),
    ("tune --workers 0", "--workers: 0 must be a positive integer"),
    ("tune --passes two", "'two' is not an integer"),
    ("build --planner {d}/missing.json --out {d}/b", "missing.json"),
    ("build --fmi-version 5", "invalid choice: 5"),
    ("build --runtime java", "invalid choice: 'java'"),
    ("build --platforms win32 --out {d}/b", "unknown platform win32 for FMI 2.0; choose host, all, or"),
    ("build --fmi-version 3 --platforms linux64 --out {d}/b", "unknown platform linux64 for FMI 3.0"),
    ("crosscheck", "the following arguments are required: --out"),
    ("crosscheck --out {d}/x --stop 0", "--stop: 0 must be a positive finite number"),
    ("crosscheck --out {d}/x --runtime java", "invalid choice: 'java'"),
    ("validate {d}/missing.fmu", "no such file"),
    ("validate {d}/bad.fmu", "not an FMU"),
    ("validate {d}/empty", "without modelDescription.xml"),
    ("validate", "the following arguments are required: fmu"),
    ("record --signal chirp", "the following arguments are required: --out"),
    ("record --signal hum --out {d}/r.csv", "invalid choice: 'hum'"),
    ("record --signal chirp --duration -1 --out {d}/r.csv", "--duration: -1 must be a positive finite number"),
    ("record --signal chirp --seed -1 --out {d}/r.csv", "--seed: -1 must be a non-negative integer"),
    ("record --signal chirp --plant-params {d}/missing.json --out {d}/r.csv", "missing.json"),
    ("identify {d}/missing.csv --model pi --out {d}/m.json", "missing.csv"),
    ("identify {d}/typo.csv --model kan --out {d}/m.json", "invalid choice: 'kan'"),
    ("identify {d}/typo.csv --model pi --out {d}/m.json", "typo.csv"),
    ("ssp --stop 0", "--stop: 0 must be a positive finite number"),
    ("ssp --fmu-dir {d}/empty --out {d}/loop.ssp", "no GrindingController.fmu there"),
    ("bench --stop -1", "--stop: -1 must be a positive finite number"),
    ("bench --repeats 0", "--repeats: 0 must be a positive integer"),
    ("bench --samples 0 --sweep", "--samples: 0 must be a positive integer"),
    ("bench --fmu-dir {d}/empty", "no GrindingController.fmu there"),
    ("sweep {d}/missing.toml", "missing.toml"),
    ("sweep {d}/sweep.toml --out {d}/s", "unknown parameter 'plant.spool'"),
    ("sweep {d}/sweep.toml --samples 0", "--samples: 0 must be a positive integer"),
    ("sweep {d}/sweep.toml --workers 0", "--workers: 0 must be a positive integer"),
    ("sweep {d}/sweep.toml --retries -1", "--retries: -1 must be a non-negative integer"),
    ("info {d}/bad.fmu", "not an FMU"),
    ("info {d}/schema.fmu", "schema.fmu: not a valid FMU: line 2: Element 'fmiModelDescription', attribute 'colour'"),
    ("info {d}/missing.fmu", "no such file"),
    ("frobnicate", "invalid choice: 'frobnicate'"),
    ("", "the following arguments are required: COMMAND"),
]


@pytest.mark.parametrize("args, fragment", BAD, ids=[a or "(none)" for a, _ in BAD])
def test_bad_input_exits_2_with_one_line_naming_the_fault(args, fragment, files, capsys):
    argv = args.format(d=files).split()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("grindfmu"), err
    assert fragment.format(d=files) in err, err


def test_the_table_tries_every_command():
    commands = set(build_parser()._subparsers._group_actions[0].choices)
    assert commands <= {args.split()[0] for args, _ in BAD if args}


def test_version_and_help_exit_0_and_help_states_the_defaults(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("grindfmu ")
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: the FMUs' default experiment, 0.001)" in text and "(default: step)" in text
    assert "(default: the FMU's start value, psmc)" in text  # the FMU's defaults, not a second set


def test_a_valid_set_reaches_the_run_and_its_json(tmp_path, capsys):
    assert main(["run", "--engine", "python", "--case", "step", "--stop", "0.2", "--set", "T=0.002s", "--step",
                 "0.004", "--set", "plant.m_l=2.5", "--out", str(tmp_path), "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["parameters"] == {"T": 0.002, "plant.m_l": 2.5} and summary["step_s"] == 0.004


def test_validate_finds_a_junk_binary_and_exits_1_naming_it(files, capsys):
    assert main(["validate", str(files / "junk" / "GrindingController.fmu")]) == 1
    out = capsys.readouterr().out
    assert "binaries/linux64/GrindingController.so: not a shared library for linux64" in out
