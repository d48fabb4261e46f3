# Diagnostic overlay on w_latent.yaml: z_E is the agents' true driver style (standardised), not
# q(z | tau_E). If the policy cannot use a z that carries the style, the inference network is not
# what holds style R2 down. Generated traffic only (real HighD has no style columns).
#   intentlab fit --config configs/maairl/base.yaml --config configs/maairl/w_latent.yaml \
#     --config configs/maairl/oracle_latent.yaml
trainer:
  logger:
    init_args:
      run_name: maairl-w-latent-oracle
model:
  init_args:
    latent_dim: 4
    latent_source: oracle
