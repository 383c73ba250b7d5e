# The laptop profile, used when `snakemake` runs with no --profile: all cores of this machine.
cores: all
# Every rule runs a script (no shell command to print): printshellcmds would only print "Shell command: None".
printshellcmds: false
keep-incomplete: false
# No quiet: a dry run lists each job and why it runs, and quiet rules would drop a failed job's rule and log from the
# console and every job from the complete log (.snakemake/log/). `make demo` shortens its own console (Makefile).
rerun-triggers: [mtime, params, input, software-env, code]
