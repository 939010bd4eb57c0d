#!/usr/bin/env bash
# Mutation testing of the core modules with cosmic-ray, each against its own fast tests (tests/mutation/README.md).
#
# cosmic-ray mutates the sources IN PLACE: run this in a scratch clone with its own editable install,
# never in a working tree you edit. Usage: tests/mutation/run.sh [MODULE ...]  (default: all five)
# Environment: SAMPLE (mutants kept per module, default 100; 0 = all), SEED (default 0), OUT (default
# out/mutation).
set -euo pipefail
cd "$(dirname "$0")/../.."
SAMPLE=${SAMPLE:-100} SEED=${SEED:-0} OUT=${OUT:-out/mutation}
FAST="tests/test_spec_conformance.py tests/test_docs.py::test_every_generated_block_and_value_of_every_page_is_current"
declare -A MODULE=(
  [trackers]=fmu_src/controller/trackers.py [planner]=fmu_src/controller/planner.py
  [hysteresis]=fmu_src/controller/hysteresis.py [plant]=fmu_src/plant/model.py
  [metrics]=build_tools/experiments/metrics.py)
declare -A TESTS=(
  [trackers]="$FAST tests/test_trackers.py" [planner]="$FAST tests/test_planner.py tests/test_closed_loop.py"
  [hysteresis]="tests/test_hysteresis.py" [plant]="$FAST tests/test_plant.py" [metrics]="tests/test_metrics.py")
mkdir -p "$OUT"
for name in "${@:-trackers planner hysteresis plant metrics}"; do
  for n in $name; do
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
