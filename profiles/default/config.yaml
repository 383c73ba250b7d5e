# The laptop profile, used when `snakemake` runs with no --profile: all cores of this machine.
cores: all
printshellcmds: true
keep-incomplete: false
rerun-triggers: [mtime, params, input, software-env, code]
