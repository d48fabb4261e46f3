# Two variants of the lane-change warm start (configs/sweeps/maairl_lane_change_cpu.yaml's
# bc_warm_start: 405 iterations of cloning on the trajectory ELBO, then 15 epochs of Algorithm 1,
# z in 4 dimensions), in the style-visible traffic, the full model, 30 epochs in all:
#   latent_8: the same schedule with z in 8 dimensions: does a wider z carry the manoeuvre's
#     onset better (recall from the agent's own z: 0.28 with 4, 0.98 with the recorded manoeuvre)?
#   short_warm_start: 135 iterations (5 epochs) of cloning, then 25 of Algorithm 1: do the
#     lane-change modes survive at a lower cost in ADE (1.06 m against 0.50 m)?
# Compared with bc_warm_start's seeds in maairl-lane-change-cpu (docs/results/maairl_traffic.md).
# Takes about 28 min on 2 cores (measured: 6 runs of 249-321 s, one after another, partly beside short
# test runs); resumable (run it again).
name: maairl-lane-change-variants-cpu
base: [configs/maairl/base.yaml, configs/maairl/style_visible.yaml, configs/maairl/w_latent.yaml]
variants:
  latent_8:
    overrides: {trainer.max_epochs: 30, model.init_args.bc_warmup_steps: 405, model.init_args.latent_dim: 8}
  short_warm_start:
    overrides: {trainer.max_epochs: 30, model.init_args.bc_warmup_steps: 135}
seeds: [0, 1, 2]
reference: short_warm_start
metrics:
  - test/ade_min
  - test/fde_min
  - test/ade_posterior
  - test/lane_change_rate
  - test/expert_lane_change_rate
  - test/lane_change_rate_posterior
  - test/lane_change_recall_posterior
  - test/lane_change_both_modes
  - test/lane_change_auc
  - test/style_r2_desired_speed
  - test/bad_final_rate
