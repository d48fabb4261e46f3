# Predict-the-Goal (I-SNN paper, appendix 10) at the CPU scale; a method file goes on top:
#   intentlab fit --config configs/isnn/goal/base.yaml --config configs/isnn/goal/ids.yaml
# Paper scale (64 x 64 images): add --config configs/isnn/goal/paper_scale.yaml
seed_everything: 0
trainer:
  max_epochs: 10
  accelerator: cpu
  devices: 1
  log_every_n_steps: 25
  logger:
    class_path: intentlab.tracking.IntentlabMLFlowLogger
    init_args:
      experiment_name: isnn-goal
data:
  class_path: datamodules.predict_the_goal.PredictTheGoalDataModule
  init_args:
    num_targets: 5
    image_size: 32
    target_radius: 0.07
    num_train: 20000
    num_val: 1000
    num_test: 2000
    batch_size: 64
    seed: 0
model:
  class_path: lightning_modules.intention_policy.IntentionPolicy
  init_args:
    # the appendix's comparison: standard-normal z for IDS as for the CVAE, one conv layer
    intention_prior: normal
    intention_dim: 5
    num_samples: 5
    loss: l1
    # b, SNN's temperature: log r(z) = -L(z) / b with L the L1 error of the predicted position in
    # units of the image side (targets have radius 0.07); IDS, MC and the NN do not depend on it
    likelihood_scale: 0.05
    hit_radius: ${data.init_args.target_radius}
    trunk_channels: [32]
    trunk_kernel_sizes: [5]
    trunk_strides: [2]
    lr: 0.003
checkpoint:
  monitor: val/min_dist
  mode: min
