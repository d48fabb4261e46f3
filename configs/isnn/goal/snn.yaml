# I-SNN trained by SNN on Predict-the-Goal; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: goal-snn
model:
  init_args:
    objective: snn
