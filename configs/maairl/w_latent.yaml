# The full model: LSTM policy and latent z (Table 1, "w/ latent"); use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: maairl-w-latent
model:
  init_args:
    latent_dim: 4
    recurrent: true
