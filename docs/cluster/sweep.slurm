#!/bin/bash
# A sweep as a Slurm array job: each task runs one shard (task k runs the runs with
# k mod N = its index), all into one shared folder; then one job merges them.
#
#   sbatch --array=0-15 docs/cluster/sweep.slurm sweeps/iv_b_gain_exponent.ron /shared/sweep
#   # when every task has finished (or: sbatch --dependency=afterok:<jobid> ...):
#   clusterspace sweep merge /shared/sweep
#
# clusterspace reads SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT
# itself. A task that failed can simply be resubmitted (sbatch --array=7 ...): the runs it
# had finished are skipped.
#SBATCH --job-name=clusterspace-sweep
#SBATCH --cpus-per-task=8
#SBATCH --time=02:00:00
#SBATCH --output=clusterspace-sweep-%A_%a.out
set -euo pipefail
sweep_file=${1:?usage: sbatch --array=0-N sweep.slurm SWEEP.ron OUT_DIR}
out_dir=${2:?usage: sbatch --array=0-N sweep.slurm SWEEP.ron OUT_DIR}
clusterspace sweep "$sweep_file" --out "$out_dir" --threads "${SLURM_CPUS_PER_TASK:-1}"
