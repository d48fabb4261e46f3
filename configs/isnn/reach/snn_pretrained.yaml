# SNN with the conv trunk initialised from the deterministic network, as the paper did for both
# I-SNN training algorithms (section 5.2); prior sampling, as for snn.yaml. The checkpoint is an
# input (see ids_pretrained.yaml): the sweep passes the nn child's best.ckpt (its state
# selected by val/best_loss_prior); by hand, add
#   --model.init_args.init_trunk_from checkpoints/isnn-reach/reach-nn/best.ckpt
trainer:
  logger:
    init_args:
      run_name: reach-snn-pretrained
model:
  init_args:
    objective: snn
    test_sampling: prior
    init_trunk_from: required-set-model.init_args.init_trunk_from
