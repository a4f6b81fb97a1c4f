#!/usr/bin/env bash
# One shard of a sweep: a Slurm array task flies the flights whose index is its task's number
# modulo the array's size (wind-driver reads SLURM_ARRAY_TASK_ID, _MIN and _COUNT itself).
# Submitted by submit.sh, which sets the array (--array=0-(N-1)) and exports SPEC and OUT;
# by hand:  sbatch --array=0-3 --export=ALL,SPEC=config/sweeps/forest.toml,OUT=$PWD/out/forest sweep.sbatch
#SBATCH --job-name=wind-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
: "${SPEC:?export SPEC=path/to/spec.toml}" "${OUT:?export OUT=folder shared by every node}"
# Each task's flights run one at a time per CPU it was given; a rerun of a failed task resumes.
exec "${WIND_DRIVER:-wind-driver}" sweep "$SPEC" --out "$OUT" --jobs "${SLURM_CPUS_PER_TASK:-1}"
