# IDS with the conv trunk initialised from the deterministic network (run nn.yaml first).
trainer:
  logger:
    init_args:
      run_name: reach-ids-pretrained
model:
  init_args:
    objective: ids
    init_trunk_from: checkpoints/isnn-reach/reach-nn/last.ckpt
