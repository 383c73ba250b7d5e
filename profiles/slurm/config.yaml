# SLURM cluster profile: `snakemake --profile profiles/slurm` (pip install -e '.[slurm]', i.e.
# snakemake-executor-plugin-slurm; checked with 2.8.0 on SLURM 22.05 by ci/slurm-cluster-test).
# Every rule's threads, mem_mb and runtime (minutes) become the job's request (--cpus-per-task, --mem, -t). They
# must fit a node: on SLURM 22.05 sbatch refuses a mem_mb above every node's RealMemory, and a job asking more
# threads than a node's CPUs stays pending forever (Reason=PartitionConfig). Snakemake also applies profiles/default.
executor: slurm
jobs: 100
latency-wait: 60
retries: 1
printshellcmds: false  # every rule runs a script: there is no shell command to print
rerun-triggers: [mtime, params, input, software-env, code]
default-resources:
  mem_mb: 2000
  runtime: 30
# Without slurmdbd (no accounting), sacct cannot answer: ask squeue, or the run hangs. squeue sees a finished job
# only for MinJobAge seconds (slurm.conf, 300 by default); below 3 x slurm-init-seconds-before-status-checks
# (3 x 40 s) the plugin falls back to sacct on its own whenever the sacct binary is installed.
slurm-status-command: squeue
