# Ablation "w/o latent": LSTM policy, no z and no inference network; use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: maairl-wo-latent
model:
  init_args:
    latent_dim: 0
    recurrent: true
