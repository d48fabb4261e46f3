# Diagnostic overlay on w_latent.yaml: z_E is the agent's own recorded manoeuvre (lanes moved, and
# when it crosses a marking; LatentMultiAgentAIRL.manoeuvre_latent), not q(z | tau_E): a decoder
# given the answer. If rolled out from this z the policy still does not change lanes
# (test/lane_change_recall_posterior: the share of the experts' lane changers whose rollout from
# their own z ends in another lane), the policy, not the inference network, is what keeps the
# lane changes out of z's reach.
#   intentlab fit --config configs/maairl/base.yaml --config configs/maairl/w_latent.yaml \
#     --config configs/maairl/style_visible.yaml --config configs/maairl/oracle_manoeuvre.yaml
trainer:
  logger:
    init_args:
      run_name: maairl-w-latent-manoeuvre
model:
  init_args:
    latent_dim: 4
    latent_source: manoeuvre
