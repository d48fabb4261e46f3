# I-SNN trained by IDS on Predict-the-Goal; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: goal-ids
model:
  init_args:
    objective: ids
