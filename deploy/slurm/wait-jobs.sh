#!/usr/bin/env bash
# Wait until the given Slurm jobs (array jobs included) have finished, then
# exit 0 only if every job/array task ended COMPLETED.
#
#   wait-jobs.sh JOBID...     (needs SLURM_CONF for a non-default cluster)
# Env: WAIT_JOBS_TIMEOUT (600 s), WAIT_JOBS_POLL (2 s).
#
# There is no accounting database, so the final state comes from
# `scontrol show job` (kept MinJobAge seconds after the end); we remember the
# last state seen per job in case the record is purged between polls.
set -euo pipefail

[ $# -ge 1 ] || { echo "usage: $0 JOBID..." >&2; exit 2; }
timeout=${WAIT_JOBS_TIMEOUT:-600}
poll=${WAIT_JOBS_POLL:-2}
deadline=$((SECONDS + timeout))
declare -A last=() # JobId (one per array task) -> last JobState seen
declare -A name=() # JobId -> printable id (ARRAYID_TASK for array tasks)
declare -A seen=() # requested id -> 1 once scontrol knew it

# Value of KEY=VALUE in a `scontrol show job -o` line ("" if absent).
field() { if [[ " $2" =~ \ $1=([^ ]*) ]]; then echo "${BASH_REMATCH[1]}"; fi; }

is_final() {
    case $1 in
        COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | PREEMPTED | BOOT_FAIL | DEADLINE | OUT_OF_MEMORY | DEPENDENCY_NEVER_SATISFIED) return 0 ;;
        *) return 1 ;;
    esac
}

while :; do
    busy=0
    for id in "$@"; do
        if ! out=$(scontrol show job -o "$id" 2>&1); then
            # Unknown id: fine if purged after we saw it, an error if never
            # seen; anything else (controller busy/restarting) is retried.
            if grep -q 'Invalid job id' <<<"$out" && [ -z "${seen[$id]:-}" ]; then
                echo "wait-jobs: job $id unknown to slurmctld" >&2
                exit 2
            fi
            busy=1
            continue
        fi
        seen[$id]=1
        while read -r line; do
            jid=$(field JobId "$line")
            [ -n "$jid" ] || continue
            st=$(field JobState "$line")
            # Without kill_invalid_depend such a job would stay PENDING forever.
            [ "$(field Reason "$line")" != DependencyNeverSatisfied ] || st=DEPENDENCY_NEVER_SATISFIED
            last[$jid]=$st
            aid=$(field ArrayJobId "$line")
            name[$jid]=${aid:+${aid}_$(field ArrayTaskId "$line")}
            name[$jid]=${name[$jid]:-$jid}
            is_final "$st" || busy=1
        done <<<"$out"
    done
    [ $busy -eq 1 ] || break
    if [ $SECONDS -ge $deadline ]; then
        echo "wait-jobs: timeout after ${timeout}s" >&2
        for j in "${!last[@]}"; do echo "${name[$j]} ${last[$j]}" >&2; done
        exit 1
    fi
    sleep "$poll"
done

# Report "ID STATE" per job/array task; fail unless all COMPLETED.
for j in "${!last[@]}"; do echo "${name[$j]} ${last[$j]}"; done | sort -V
for j in "${!last[@]}"; do [ "${last[$j]}" = COMPLETED ] || exit 1; done
