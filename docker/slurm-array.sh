#!/usr/bin/env bash
# A Slurm array running `vapo-synth batch`: task i (counted from the array's first index) renders shards
# i, i + N, i + 2N, ... where N is the array's size, into a shared folder. Resubmitting the array after a
# failure redoes only the shards without a verifying manifest.
#
#   sbatch --export=JOB=/shared/job.json,OUT=/shared/out docker/slurm-array.sh
#   sbatch --export=ALL,JOB=/shared/job.json,OUT=s3://vapo-train/lm-pbr/run-1 docker/slurm-array.sh
#
# OUT may be a bucket (s3://bucket/prefix): each task uploads its shards as they complete (manifest last),
# staged in SCRATCH (default: $TMPDIR, node-local on most clusters). Credentials come from the task's
# environment (AWS_ACCESS_KEY_ID, ..., AWS_PROFILE with ~/.aws/credentials, AWS_ENDPOINT for an
# S3-compatible store), which --export=ALL passes on.
#
#SBATCH --job-name=vapo-synth
#SBATCH --array=0-3
#SBATCH --gpus-per-task=1
#SBATCH --cpus-per-task=4
#SBATCH --time=12:00:00
set -euo pipefail
: "${JOB:?set JOB to the job spec}" "${OUT:?set OUT to the output folder}"
# vapo-synth reads SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_MIN itself.
exec vapo-synth batch "$JOB" --out "$OUT" --workers "${SLURM_ARRAY_TASK_COUNT:?not in a Slurm array}" \
  ${SCRATCH:+--scratch "$SCRATCH"}
