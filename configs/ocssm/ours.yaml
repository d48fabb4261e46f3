# Ours: static discovery variance sigma_O^2, dynamics variance sigma_D^2 fitted by BMR (eq. 3).
# Use after base.yaml and ssm.yaml.
trainer:
  logger:
    init_args:
      run_name: ocssm-ours
model:
  init_args:
    discovery_prior: static
    rollout_objective: best
