# I-SNN trained by MC on the reach task; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: reach-mc
model:
  init_args:
    objective: mc
