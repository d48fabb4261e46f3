# IDS with the conv trunk initialised from the deterministic network. The checkpoint is an input
# of this variant, not a fixed path: the sweep (configs/sweeps/reach_table1_cpu.yaml) passes the
# nn child's best.ckpt (its state selected by val/best_loss_prior); by hand, run nn.yaml first
# and add
#   --model.init_args.init_trunk_from checkpoints/isnn-reach/reach-nn/best.ckpt
# Without it the run stops before any data is generated, naming this option.
trainer:
  logger:
    init_args:
      run_name: reach-ids-pretrained
model:
  init_args:
    objective: ids
    init_trunk_from: required-set-model.init_args.init_trunk_from
