# The full model: LSTM policy and latent z (Table 1, "w/ latent"); use after base.yaml.
# q(z | tau) reads the agent's normalised actions beside its state encodings (tau = {(s_t, a_t)},
# section 4.2): with the state encodings alone it collapses onto the prior (style R2 of the
# desired speed 0.07 against 0.55 in configs/maairl/style_visible.yaml's traffic, 3 seeds each;
# docs/results/maairl_traffic.md). The recorded Table 1 sweep pins `states`.
trainer:
  logger:
    init_args:
      run_name: maairl-w-latent
model:
  init_args:
    latent_dim: 4
    recurrent: true
    inference_input: states_actions
