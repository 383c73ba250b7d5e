# The laptop profile, used when `snakemake` runs with no --profile: all cores of this machine.
cores: all
# Every rule runs a script (no shell command to print): printshellcmds would only print "Shell command: None".
printshellcmds: false
keep-incomplete: false
rerun-triggers: [mtime, params, input, software-env, code]
