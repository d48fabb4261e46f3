# The CVAE baseline of the appendix (generation network = the I-SNN); use after base.yaml.
trainer:
  logger:
    init_args:
      run_name: goal-cvae
model:
  init_args:
    objective: cvae
    test_sampling: prior
    kl_weight: 0.05   # = likelihood_scale: the ELBO of a Laplace likelihood with scale b, times b
    kl_anneal_steps: 500
