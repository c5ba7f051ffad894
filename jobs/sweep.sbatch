#!/bin/bash
# Slurm job array over a sweep table: one task per row of jobs/sweep.tsv (after its header line).
#   sbatch --array=0-$(( $(wc -l < jobs/sweep.tsv) - 2 )) jobs/sweep.sbatch
# Each task runs `rheodem run` on the base scene with the row's values as --set overrides and writes to
# $SWEEP_OUT/<row name>/. Columns of the table: name, then scene keys (section.key) as headers.
#SBATCH --job-name=rheodem-sweep
#SBATCH --ntasks=1
#SBATCH --output=rheodem-sweep-%A_%a.out
set -euo pipefail
ROOT=${RHEODEM_ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}
TABLE=${SWEEP_TABLE:-$ROOT/jobs/sweep.tsv}
SCENE=${SWEEP_SCENE:-$ROOT/scenes/default.toml}
OUT=${SWEEP_OUT:-$PWD/sweep}
task=${SLURM_ARRAY_TASK_ID:?run as a Slurm array task (sbatch --array=...)}

mapfile -t lines < <(grep -v '^\s*#' "$TABLE" | sed '/^\s*$/d')
IFS=$'\t' read -r -a keys <<< "${lines[0]}"
row=$((task + 1))
if ((row >= ${#lines[@]})); then echo "task $task: no row $row in $TABLE" >&2; exit 2; fi
IFS=$'\t' read -r -a values <<< "${lines[$row]}"
name=${values[0]}
args=()
for ((k = 1; k < ${#keys[@]}; ++k)); do args+=(--set "${keys[$k]}=${values[$k]}"); done
exec "$ROOT/build/rheodem" run "$SCENE" "${args[@]}" --out "$OUT/$name"
