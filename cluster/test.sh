#!/usr/bin/env bash
# The sharded evaluation on a real Slurm cluster, end to end (`make cluster-test`):
#
#   cluster/test.sh PIXTRACK
#
# 1. installs Debian's slurm-wlm and munge if missing (exit 3, saying so, when they cannot be installed);
# 2. starts a single-node cluster under a temporary folder (cluster/local_cluster.sh: munged, slurmctld, slurmd,
#    this machine's cores);
# 3. tracks the workload unsharded, as one `pixtrack eval` outside Slurm: the reference;
# 4. submits the same evaluation as a job array (`sbatch --array=0-1`, cluster/eval_array.sbatch, one shard per
#    task), merges the shards (`pixtrack merge`) and checks that the merged frames.csv holds the reference's rows,
#    timing columns aside (cluster/same_rows.py);
# 5. submits it again into new folders, cancels one array task in the middle of its second track (`scancel`),
#    resubmits the array (the finished shard is kept, the killed one resumed), merges, and checks again;
# 6. stops the cluster and removes the temporary folder, also on failure or interruption.
#
# The workload: the pixtrack method with the mesh template (no NeRF asset needed) on the real YCB-Video frames
# 1-12 of videos 0001 and 0002, RGB-D, objects 003_cracker_box, 004_sugar_box, 006_mustard_bottle: four tracks,
# 48 frames. YCB_ROOT is the data (default: ../shared/ycb). CLUSTER_FRAMES overrides the frame range.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
[ $# -eq 1 ] || { echo "usage: $0 PIXTRACK" >&2; exit 2; }
pixtrack=$(realpath "$1")
[ -x "$pixtrack" ] || { echo "cluster-test: $1 is not an executable" >&2; exit 1; }
ycb=${YCB_ROOT:-$here/../../shared/ycb}
[ -f "$ycb/data/0001/000001-meta.mat" ] || { echo "cluster-test: no real frames at $ycb/data/0001 (set YCB_ROOT)" >&2; exit 1; }
ycb=$(realpath "$ycb")
frames=${CLUSTER_FRAMES:-1:12}

"$here/local_cluster.sh" install || exit $?

work=$(mktemp -d /tmp/pixtrack-cluster.XXXXXX)
cleanup() {
    local rc=$?
    "$here/local_cluster.sh" stop "$work/slurm" || true
    rm -rf "$work"
    exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM
t0=$(date +%s)
eval "$("$here/local_cluster.sh" start "$work/slurm")"
mkdir -p "$work/log"

args=(--method pixtrack --template mesh --dataset "$ycb" --ycb-root "$ycb" --mode rgbd --frames "$frames"
      --objects 003_cracker_box,004_sugar_box,006_mustard_bottle --videos 0001,0002)
shards=2

# waits until job $1 has left the queue; fails naming the task when one did not complete
wait_job() {
    local job=$1 expect=${2:-COMPLETED}
    while [ -n "$(squeue -h -j "$job" -o %i 2>/dev/null)" ]; do sleep 0.3; done
    local states
    states=$(scontrol show job "$job" 2>/dev/null | grep -o 'JobState=[A-Z_]*' || true)
    echo "cluster-test: job $job ended:" $(echo "$states" | sort | uniq -c) >&2
    if [ -z "$states" ] || { [ "$expect" = COMPLETED ] && echo "$states" | grep -qv '=COMPLETED$'; }; then
        tail -n 5 "$work"/log/*.out >&2 || true
        echo "cluster-test: FAIL: a task of job $job did not complete" >&2
        return 1
    fi
}

submit() { # RUNS -> job id
    sbatch --parsable --array=0-$((shards - 1)) --cpus-per-task=1 --chdir="$work" \
        --export=ALL,RAYON_NUM_THREADS=1 -o "$work/log/%A_%a.out" \
        "$here/eval_array.sbatch" "$pixtrack" "$1" "$shards" "${args[@]}"
}

rows() { # lines of a per-frame CSV, header included (0 when missing)
    if [ -f "$1" ]; then wc -l < "$1"; else echo 0; fi
}

echo "cluster-test: the unsharded reference (one pixtrack eval, outside Slurm)" >&2
"$pixtrack" eval "${args[@]}" --out "$work/runs/unsharded" > /dev/null 2> "$work/log/unsharded.err" ||
    { cat "$work/log/unsharded.err" >&2; exit 1; }
total=$(($(rows "$work/runs/unsharded/frames.csv") - 1))
echo "cluster-test: $total rows" >&2

echo "cluster-test: the job array, ${shards} shards" >&2
job=$(submit "$work/runs/a")
wait_job "$job"
"$pixtrack" merge "$work"/runs/a/shard_* --ycb-root "$ycb" --out "$work/runs/a_all" > /dev/null 2>> "$work/log/merge.err"
python3 "$here/same_rows.py" "$work/runs/unsharded/frames.csv" "$work/runs/a_all/frames.csv" |
    sed 's/^/cluster-test: sharded vs unsharded: /' >&2

echo "cluster-test: the job array again, shard 1 cancelled in the middle of its second track" >&2
job=$(submit "$work/runs/b")
csv="$work/runs/b/shard_1/frames.csv"
# shard 1 holds two tracks of total/4 rows each: cancel it a few rows into the second
per_track=$((total / 4))
deadline=$(($(date +%s) + 300))
while [ "$(rows "$csv")" -lt $((1 + per_track + 3)) ]; do
    [ "$(date +%s)" -lt "$deadline" ] || { echo "cluster-test: FAIL: shard 1 wrote no rows in 300 s" >&2; exit 1; }
    sleep 0.05
done
scancel "${job}_1"
at_cancel=$(($(rows "$csv") - 1))
wait_job "$job" any
if [ -f "$work/runs/b/shard_1/summary.json" ] || [ "$at_cancel" -ge $((2 * per_track)) ]; then
    echo "cluster-test: FAIL: shard 1 finished before it was cancelled ($at_cancel rows)" >&2
    exit 1
fi
echo "cluster-test: shard 1 cancelled with $at_cancel of $((2 * per_track)) rows written; resubmitting the array" >&2
job=$(submit "$work/runs/b")
wait_job "$job"
grep -h -e "(--reuse)" -e "interrupted track" "$work"/log/"${job}"_*.out | sed -e 's/\x1b\[[0-9;]*m//g' -e 's/^/cluster-test:   /' >&2 || true
"$pixtrack" merge "$work"/runs/b/shard_* --ycb-root "$ycb" --out "$work/runs/b_all" > /dev/null 2>> "$work/log/merge.err"
python3 "$here/same_rows.py" "$work/runs/unsharded/frames.csv" "$work/runs/b_all/frames.csv" |
    sed 's/^/cluster-test: cancelled, resubmitted and merged vs unsharded: /' >&2
echo "cluster-test: PASS in $(($(date +%s) - t0)) s; stopping the cluster" >&2
