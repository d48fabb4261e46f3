# OP3-style: the dynamics prior (one shared variance) in the KL of eq. 2 and as the initial guess,
# and the mean reconstruction over rollouts instead of BMR (one rollout, as OP3 trains).
# Use after base.yaml and ssm.yaml.
trainer:
  logger:
    init_args:
      run_name: ocssm-op3
model:
  init_args:
    discovery_prior: dynamics
    rollout_objective: mean
    train_rollouts: [[0, 1]]
