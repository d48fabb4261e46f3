# Latent MA-AIRL in the style-visible traffic (configs/maairl/style_visible.yaml): does a
# behaviour-cloning warm start give z the lane changes (the paper's Figure 3 reading)? The full
# model two ways, both 30 epochs: Algorithm 1 throughout, and 405 iterations (15 epochs) of the
# warm start (bc_warmup_steps: the trajectory ELBO of eq. 9, teacher-forced) before 15 epochs of
# Algorithm 1. The oracle diagnostics behind it are in docs/results/maairl_traffic.md.
# Takes about 42 min alone on 2 cores (measured: 10 runs of 2.8-5.6 min, one after another); resumable
# (run it again).
name: maairl-lane-change-cpu
base: [configs/maairl/base.yaml, configs/maairl/style_visible.yaml, configs/maairl/w_latent.yaml]
variants:
  algorithm1:
    overrides: {trainer.max_epochs: 30}
  bc_warm_start:
    overrides: {trainer.max_epochs: 30, model.init_args.bc_warmup_steps: 405}
seeds: [0, 1, 2, 3, 4]
reference: algorithm1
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
