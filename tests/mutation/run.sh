#!/usr/bin/env bash
# Mutation testing of the core modules, each against its own fast tests (tests/mutation/README.md): the Python
# modules with cosmic-ray, the C runtime with tests/mutation/c_mutation.py.
#
# Both mutate the sources IN PLACE: run this in a scratch clone with its own editable install, never in a working
# tree you edit. Usage: tests/mutation/run.sh [MODULE ...]  (default: all ten)
# Environment: SAMPLE (mutants kept per module, default 100; 0 = all), SEED (default 0), OUT (default
# out/mutation), AGAIN=1 (the C modules: run the survivors of OUT again, after new tests).
set -euo pipefail
cd "$(dirname "$0")/../.."
SAMPLE=${SAMPLE:-100} SEED=${SEED:-0} OUT=${OUT:-out/mutation} AGAIN=${AGAIN:-0}
FAST="tests/test_spec_conformance.py tests/test_docs.py::test_every_generated_block_and_value_of_every_page_is_current"
declare -A MODULE=(
  [trackers]=fmu_src/controller/trackers.py [planner]=fmu_src/controller/planner.py
  [hysteresis]=fmu_src/controller/hysteresis.py [plant]=fmu_src/plant/model.py
  [metrics]=build_tools/experiments/metrics.py)
declare -A TESTS=(
  [trackers]="$FAST tests/test_trackers.py" [planner]="$FAST tests/test_planner.py tests/test_closed_loop.py"
  [hysteresis]="tests/test_hysteresis.py" [plant]="$FAST tests/test_plant.py" [metrics]="tests/test_metrics.py")
# the C runtime: the file in fmu_src/runtime and the tests that run the FMUs built from it (the cheap killers first)
STATES="tests/test_fmus.py::test_fmu_state_round_trip_is_bit_identical tests/test_c_twin.py::test_fmu_state_round_trip_is_bit_identical"
EVERY3="tests/test_fmi3.py::test_every_fmi3_function_returns_ok_or_an_error_with_a_message_and_never_aborts"
declare -A C_MODULE=(
  [framework]=framework.c [fmi2]=fmi2_functions.c [fmi3]=fmi3_functions.c [backend_native]=backend_native.c
  [backend_python]=backend_python.c)
declare -A C_TESTS=(
  [framework]="tests/test_guards.py tests/test_reliability.py $EVERY3 tests/test_runtime.py $STATES
               tests/test_planner.py::test_both_fmu_twins_plan_the_closed_form_cylinder_force_at_every_angle"
  [fmi2]="tests/test_guards.py tests/test_reliability.py $STATES
          tests/test_runtime.py::test_the_native_c_master_runs_the_python_fmus_without_any_python_setup"
  [fmi3]="tests/test_guards.py $EVERY3 tests/test_fmi3.py::test_the_native_master_runs_the_fmi3_fmus_without_python_as_fmpy"
  [backend_native]="tests/test_guards.py tests/test_reliability.py $STATES"
  [backend_python]="tests/test_guards.py tests/test_runtime.py tests/test_lifecycle.py
                    tests/test_fmus.py::test_fmu_state_round_trip_is_bit_identical")
# pytest -k: only the tests of the FMUs the module is in (the C twins' or the Python-backed ones, FMI 2.0 or 3.0)
declare -A C_FILTER=([backend_native]="not python" [backend_python]="python or not test_guards" [fmi2]="not fmi3"
                     [fmi3]="fmi3")
mkdir -p "$OUT"
for name in "${@:-trackers planner hysteresis plant metrics framework fmi2 fmi3 backend_native backend_python}"; do
  for n in $name; do
    if [ -n "${C_MODULE[$n]:-}" ]; then
      # shellcheck disable=SC2086  # the test list is words
      python tests/mutation/c_mutation.py "$([ "$AGAIN" = 1 ] && echo again || echo run)" "${C_MODULE[$n]}" \
        "$OUT/$n.jsonl" "$SAMPLE" "$SEED" -- -x -q -p no:cacheprovider -m 'not slow' ${C_TESTS[$n]} \
        ${C_FILTER[$n]:+-k "${C_FILTER[$n]}"}
      python tests/mutation/c_mutation.py report "$OUT/$n.jsonl"
      continue
    fi
    cat > "$OUT/$n.toml" <<TOML
[cosmic-ray]
module-path = "${MODULE[$n]}"
timeout = 60.0
excluded-modules = []
test-command = "python -m pytest -x -q -p no:cacheprovider -m 'not integration' ${TESTS[$n]}"

[cosmic-ray.distributor]
name = "local"
TOML
    rm -f "$OUT/$n.sqlite"
    cosmic-ray init "$OUT/$n.toml" "$OUT/$n.sqlite"
    cr-filter-operators "$OUT/$n.sqlite" tests/mutation/operators.toml
    [ "$SAMPLE" -gt 0 ] && python tests/mutation/sample.py "$OUT/$n.sqlite" "$SAMPLE" "$SEED"
    cosmic-ray exec "$OUT/$n.toml" "$OUT/$n.sqlite"
    cr-report "$OUT/$n.sqlite" --show-pending | tail -n 3
  done
done
