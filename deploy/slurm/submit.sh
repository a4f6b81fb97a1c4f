#!/usr/bin/env bash
# Submit a sweep as a Slurm array of SHARDS tasks and its merge as a job that runs after all of
# them succeeded. Prints "ARRAY_JOB_ID MERGE_JOB_ID" on stdout.
#
#   deploy/slurm/submit.sh SPEC OUT [SHARDS]     (SHARDS: default 4)
#
# OUT must be on a file system every node sees (the shards write OUT/shard-K-of-N/). Extra
# sbatch options (partition, account, time) go in SBATCH_* variables, which sbatch reads
# itself: SBATCH_PARTITION=short SBATCH_TIMELIMIT=01:00:00 deploy/slurm/submit.sh ...
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 SPEC OUT [SHARDS]" >&2; exit 2; }
spec=$1 out=$2 shards=${3:-4}
[[ $shards =~ ^[1-9][0-9]*$ ]] || { echo "$0: SHARDS=$shards: a whole number from 1" >&2; exit 2; }
[ -f "$spec" ] || { echo "$0: $spec: no such spec" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
out=$(cd "$out" && pwd)
# The jobs' own logs go beside the results, not into the submitting directory.
array=$(sbatch --parsable --array=0-$((shards - 1)) --chdir="$PWD" --output="$out/slurm-%A_%a.out" \
    --export=ALL,SPEC="$spec",OUT="$out" "$here/sweep.sbatch")
array=${array%%;*} # "ID;CLUSTER" on a federated site
merge=$(sbatch --parsable --dependency=afterok:"$array" --chdir="$PWD" --output="$out/slurm-%j-merge.out" \
    --export=ALL,OUT="$out" "$here/merge.sbatch")
echo "$array ${merge%%;*}"
