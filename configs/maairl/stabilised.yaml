# Algorithm 1 with the discriminator and the inference network kept in check; goes after base.yaml
# and before an ablation file. At CPU scale the plain algorithm's discriminator saturated within
# two epochs (D(generated) -> 0) and q collapsed onto the prior (KL -> 0); see the module docstring
# of lightning_modules/latent_ma_airl.py for the three remedies.
model:
  init_args:
    label_smoothing: 0.1    # expert target 0.9 in L_D
    gradient_penalty: 1.0   # R1 weight gamma on the expert states
    kl_free_bits: 0.5       # nats per latent dimension that L_Q leaves alone
