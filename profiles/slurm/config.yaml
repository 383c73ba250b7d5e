# SLURM cluster profile: `snakemake --profile profiles/slurm` (pip install snakemake-executor-plugin-slurm).
# Every rule's threads, mem_mb and runtime (minutes) become the job's request. Not yet exercised by a test here
# (the local one-node cluster test of issue 7 is still to come).
executor: slurm
jobs: 100
latency-wait: 60
retries: 1
printshellcmds: true
rerun-triggers: [mtime, params, input, software-env, code]
default-resources:
  mem_mb: 2000
  runtime: 30
# Without slurmdbd (no accounting), sacct cannot answer: ask squeue, or the run hangs.
slurm-status-command: squeue
