# A categorical part of z (3 classes: room for change left, keep, change right) beside the 4
# Gaussian dimensions, with a learned class prior (model.discrete_classes, model.discrete_prior;
# lightning_modules/components/mixed_latent.py): does a discrete z carry the lane-change choice
# that the continuous z carries only as a tendency (the paper's Figure 3 reading; recall of a lane
# change from the agent's own z 0.28, both modes among 10 prior futures in 25 % of the scenes)?
# Style-visible traffic, the full model, 30 epochs:
#   continuous_warm_start: the lane-change warm start as recorded (405 iterations of cloning, then
#     Algorithm 1), z continuous in 4 dimensions: the reference, re-run beside the others;
#   discrete_warm_start: the same with the 3 classes beside z (Gumbel temperature 1);
#   discrete_warm_start_t05: the same at Gumbel temperature 0.5 (a free knob the extension adds);
#   discrete_algorithm1: the 3 classes, Algorithm 1 from the first iteration (no warm start).
# Takes about 60 min on 2 cores (12 runs of about 5 min); resumable (run it again).
name: maairl-discrete-latent-cpu
base: [configs/maairl/base.yaml, configs/maairl/style_visible.yaml, configs/maairl/w_latent.yaml]
variants:
  continuous_warm_start:
    overrides: {trainer.max_epochs: 30, model.init_args.bc_warmup_steps: 405}
  discrete_warm_start:
    overrides:
      trainer.max_epochs: 30
      model.init_args.bc_warmup_steps: 405
      model.init_args.discrete_classes: 3
      model.init_args.discrete_prior: learned
  discrete_warm_start_t05:
    overrides:
      trainer.max_epochs: 30
      model.init_args.bc_warmup_steps: 405
      model.init_args.discrete_classes: 3
      model.init_args.discrete_prior: learned
      model.init_args.gumbel_temperature: 0.5
  discrete_algorithm1:
    overrides:
      trainer.max_epochs: 30
      model.init_args.discrete_classes: 3
      model.init_args.discrete_prior: learned
seeds: [0, 1, 2]
reference: continuous_warm_start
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
  - test/class0_prior
  - test/class1_prior
  - test/class2_prior
