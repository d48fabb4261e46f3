# The deterministic network on the reach task; use after base.yaml. Its checkpoint can initialise
# the I-SNN trunk (ids_pretrained.yaml), as the paper did.
trainer:
  logger:
    init_args:
      run_name: reach-nn
model:
  init_args:
    objective: deterministic
