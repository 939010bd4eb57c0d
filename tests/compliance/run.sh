#!/usr/bin/env bash
# The FMU Compliance Checker (modelica-tools/FMUComplianceChecker, with modelon-community/fmi-library)
# on the four FMI 2.0 FMUs of grindfmu (both runtimes), each with its input file of the 40 N step.
#
#     tests/compliance/run.sh CHECKER_SOURCE FMIL_SOURCE [WORK_DIR]
#
# CHECKER_SOURCE and FMIL_SOURCE are the two public repositories, as working trees or as git
# directories (a git directory is read at its HEAD, the library at tag 2.0.3, the one the checker
# names). Neither is on PyPI or in Debian, and the build fetches nothing: the checker's
# CMakeLists.txt clones the library itself, so that step is replaced by the given source. Needs
# cmake, a C compiler, and grindfmu installed (PATH, or GRINDFMU=path/to/grindfmu). It is not part
# of the test suite (CI has no copy of the two repositories); docs/platforms.md records its result.
# Exit status: 0 if the checker reports no error for any FMU.
set -euo pipefail
checker_src=$(realpath "$1"); fmil_src=$(realpath "$2"); work=$(realpath -m "${3:-out/compliance}")
grindfmu=${GRINDFMU:-grindfmu}
mkdir -p "$work"

copy() {  # copy SOURCE (a git directory or a working tree) at REV into DEST
  local src=$1 rev=$2 dest=$3
  rm -rf "$dest"; mkdir -p "$dest"
  if git --git-dir="$src" rev-parse --verify -q "$rev" >/dev/null 2>&1; then
    git --git-dir="$src" archive "$rev" | tar -x -C "$dest"
  elif [ -d "$src/.git" ]; then
    git -C "$src" archive "$rev" | tar -x -C "$dest"
  else
    cp -a "$src/." "$dest/"
  fi
}

if [ ! -x "$work/install/fmuCheck.linux64" ]; then
  copy "$checker_src" HEAD "$work/src"
  copy "$fmil_src" 2.0.3 "$work/src/FMIL"
  # the library's source is in place: no git clone in the ExternalProject
  sed -i 's|GIT_REPOSITORY "https://github.com/modelon-community/fmi-library.git"|DOWNLOAD_COMMAND ""|; /GIT_TAG 2.0.3/d' \
    "$work/src/CMakeLists.txt"
  mkdir -p "$work/build"
  (cd "$work/build" && cmake -DFMUCHK_INSTALL_PREFIX="$work/install" -DCMAKE_BUILD_TYPE=Release "$work/src" >cmake.log \
     && make -j2 install >make.log 2>&1) || { echo "the checker did not build; see $work/build" >&2; exit 2; }
fi
checker="$work/install/fmuCheck.linux64"

status=0
for runtime in c python; do
  "$grindfmu" crosscheck --runtime "$runtime" --out "$work/xc-$runtime" >/dev/null  # the FMUs and their 40 N inputs
  for model in GrindingController PneumaticPlant; do
    dir=$(ls -d "$work/xc-$runtime"/fmus/2.0/cs/linux64/grindfmu/*/"$model")
    log="$work/$runtime-$model.log"
    set +e
    "$checker" -l 3 -h 0.001 -s 2 -i "$dir/${model}_in.csv" -o "$work/$runtime-${model}_out.csv" \
      -e "$work/$runtime-$model.check.log" "$dir/$model.fmu" >"$log" 2>&1
    code=$?
    set -e
    # the summary: "FMU reported: N warning(s) and error(s)", "Checker reported: N Warning(s), N Error(s)"
    summary=$(sed -n '/FMU check summary:/,$p' "$work/$runtime-$model.check.log" | tr -s ' \t\n' ' ')
    echo "$runtime $model: exit $code;$summary"
    if [ $code -ne 0 ] || ! echo "$summary" | grep -q "FMU reported: 0 warning(s) and error(s) Checker reported: 0 Warning(s) 0 Error(s)"; then
      status=1
    fi
  done
done
exit $status
