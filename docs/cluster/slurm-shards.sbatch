#!/bin/bash
# A sharded encode on Slurm without Python: one array task per shard, then the merge.
#
#   jid=$(sbatch --parsable docs/cluster/slurm-shards.sbatch)
#   sbatch --dependency=afterok:"$jid" docs/cluster/slurm-merge.sbatch
#
# INPUT, PARTS and the output are on a file system every node sees. The shard count (16)
# appears in --array (0-15) and SHARDS. A failed task can be resubmitted alone
# (sbatch --array=7 docs/cluster/slurm-shards.sbatch): its part does not depend on where it ran.
#SBATCH --job-name=plf-shards
#SBATCH --array=0-15
#SBATCH --cpus-per-task=8
#SBATCH --mem=8G
#SBATCH --time=02:00:00
set -euo pipefail
SHARDS=16
INPUT=${INPUT:-/shared/capture}
PARTS=${PARTS:-/shared/parts}
mkdir -p "$PARTS"
plf-eval encode "$INPUT" --no-manifest --backend sh:4:2560 -O quantize=q8 \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" -o "${PARTS}/shard-${SLURM_ARRAY_TASK_ID}.plfpart" --quiet
