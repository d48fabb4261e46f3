# I-SNN trained by IDS on the reach task; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: reach-ids
model:
  init_args:
    objective: ids
