# The deterministic network (no intention module) on Predict-the-Goal; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: goal-nn
model:
  init_args:
    objective: deterministic
