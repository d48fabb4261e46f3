# SNN with the conv trunk initialised from the deterministic network (run nn.yaml first), as the
# paper did for both I-SNN training algorithms (section 5.2); prior sampling, as for snn.yaml.
trainer:
  logger:
    init_args:
      run_name: reach-snn-pretrained
model:
  init_args:
    objective: snn
    test_sampling: prior
    init_trunk_from: checkpoints/isnn-reach/reach-nn/last.ckpt
