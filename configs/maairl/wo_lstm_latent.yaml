# Ablation "w/o lstm & latent": feed-forward policy on the current encoding, no z; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: maairl-wo-lstm-latent
model:
  init_args:
    latent_dim: 0
    recurrent: false
