# I-SNN trained by MC on Predict-the-Goal; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: goal-mc
model:
  init_args:
    objective: mc
