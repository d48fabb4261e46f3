# Follow-up of configs/sweeps/maairl_discrete_latent_cpu.yaml, where 3 classes beside a 4-D
# Gaussian z went unused (per class of z the same lane-change rate; q's classes hold lane changers
# and keepers alike): is the class ignored because the Gaussian part already carries what it would,
# or because the straight-through Gumbel-softmax gives it no usable signal? Narrow the Gaussian
# part, so that the class is the only (or the main) channel:
#   classes_only: z is the 3 classes alone (latent_dim 0);
#   classes_and_1d: the 3 classes beside one Gaussian dimension (room for the desired speed).
# Style-visible traffic, the full model, the lane-change warm start (405 iterations of cloning,
# then Algorithm 1), 30 epochs, learned class prior, Gumbel temperature 1.
# Takes about 30 min on 2 cores (6 runs of about 5 min); resumable (run it again).
name: maairl-discrete-only-cpu
base: [configs/maairl/base.yaml, configs/maairl/style_visible.yaml, configs/maairl/w_latent.yaml]
variants:
  classes_and_1d:
    overrides:
      trainer.max_epochs: 30
      model.init_args.bc_warmup_steps: 405
      model.init_args.latent_dim: 1
      model.init_args.discrete_classes: 3
      model.init_args.discrete_prior: learned
  classes_only:
    overrides:
      trainer.max_epochs: 30
      model.init_args.bc_warmup_steps: 405
      model.init_args.latent_dim: 0
      model.init_args.discrete_classes: 3
      model.init_args.discrete_prior: learned
seeds: [0, 1, 2]
reference: classes_and_1d
metrics:
  - test/ade_min
  - test/fde_min
  - test/ade_posterior
  - test/lane_change_rate
  - test/expert_lane_change_rate
  - test/lane_change_both_modes
  - test/lane_change_recall_posterior
  - test/lane_change_auc
  - test/style_r2_desired_speed
  - test/bad_final_rate
  - test/lane_change_rate_class0
  - test/lane_change_rate_class1
  - test/lane_change_rate_class2
  - test/expert_lane_change_rate_class0
  - test/expert_lane_change_rate_class1
  - test/expert_lane_change_rate_class2
  - test/class0_share
  - test/class1_share
  - test/class2_share
