#!/usr/bin/env bash
# Join a sweep's shards once every array task has ended well (submit.sh makes this job depend on
# the array with afterok): OUT/runs.csv, summary.csv and summary.png, as one process would write.
#SBATCH --job-name=wind-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%j-merge.out
set -euo pipefail
: "${OUT:?export OUT=the folder the shards wrote into}"
exec "${WIND_DRIVER:-wind-driver}" sweep merge "$OUT" --out "$OUT"
