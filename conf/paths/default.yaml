# All paths come from here (style.md B.3 rule 4). Relative to the directory nlsysid-run
# is started from (Hydra >= 1.2 does not chdir); override e.g. paths.log_dir=/data/logs.
root_dir: ${hydra:runtime.cwd}
log_dir: ${paths.root_dir}/logs
results_dir: ${paths.root_dir}/results
