# Algorithm 1 with the discriminator and the inference network kept in check; goes after base.yaml
# and before an ablation file. At CPU scale the plain algorithm's discriminator saturated within
# two epochs (D(generated) -> 0) and q collapsed onto the prior (KL -> 0); with label smoothing,
# R1 and free bits alone the reward fell without limit off the road and the generator diverged.
# See the module docstring of lightning_modules/latent_ma_airl.py for each remedy.
model:
  init_args:
    label_smoothing: 0.1    # expert target 0.9 in L_D
    gradient_penalty: 1.0   # R1 weight gamma on the expert states
    kl_free_bits: 0.5       # nats per latent dimension that L_Q leaves alone
    reward_bound: 10.0      # r = 10 tanh(r_raw / 10): the adversarial term stays below about 10 + log pi
    discriminator_every: 2  # two generator updates per discriminator update
