#!/bin/bash
# The merge after docs/cluster/slurm-shards.sbatch (submitted with --dependency=afterok).
#SBATCH --job-name=plf-merge
#SBATCH --cpus-per-task=2
#SBATCH --mem=16G
#SBATCH --time=00:30:00
set -euo pipefail
PARTS=${PARTS:-/shared/parts}
OUTPUT=${OUTPUT:-/shared/capture.plf}
plf-eval merge "${PARTS}"/shard-*.plfpart --compress zstd -o "$OUTPUT"
