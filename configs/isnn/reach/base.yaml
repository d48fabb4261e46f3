# Simulated multi-object reach (I-SNN paper, section 5): MuJoCo scene, scripted demonstrations
# (three per configuration, one per object), windows of K steps (one z per window), L1 loss,
# N = 5, z in {0..4}^5, Adam. A method file goes on top:
#   intentlab fit --config configs/isnn/reach/base.yaml --config configs/isnn/reach/ids.yaml
# fit ends with a test: open-loop loss on held-out configurations, then the closed-loop
# evaluation of Table 1 (10 new configurations x 20 trials) logged as eval/*; I-SNN policies are
# evaluated with optimistic and with prior z (eval/optimistic/*, eval/prior/*).
#
# CPU scale (2 cores): 1,404 configurations (3x the paper's 468, cheap to simulate and the
# strongest lever against overfitting placements), windows of K = 10 steps (about half a
# demonstration; with K = 4 one z could stand for a direction of travel instead of an object),
# 13 windows per batch (130 frames), a light trunk (16/32/32 channels, strides 2/2/1 -> 16 x 16
# keypoint maps, replicate padding), attention gain C, 2 epochs (7.5k steps) with the learning
# rate decayed by a cosine to 0.1x; demonstrations with execution noise (the demonstrator's
# defaults, datamodules/sims/reach_demonstrator.py).
seed_everything: 0
trainer:
  max_epochs: 2
  accelerator: cpu
  devices: 1
  log_every_n_steps: 50
  logger:
    class_path: intentlab.tracking.IntentlabMLFlowLogger
    init_args:
      experiment_name: isnn-reach
  callbacks:
    - class_path: lightning_modules.reach_evaluation.ClosedLoopReachEvaluation
      init_args:
        num_configs: 10
        trials: 20
        max_steps: 150
data:
  class_path: datamodules.reach.ReachDataModule
  init_args:
    num_configs: 1404
    window: 10
    batch_size: 13
    image_size: 64
    seed: 0
model:
  class_path: lightning_modules.intention_policy.IntentionPolicy
  init_args:
    intention_prior: multinomial
    intention_dim: 5
    num_samples: 5
    loss: l1
    # b, SNN's temperature: log r(z) = -L(z) / b with L the L1 error summed over the window's 10
    # steps and 3 axes of *standardised* actions (units of the demonstrations' per-axis std); at
    # b = 1 a z heading for the wrong object gets weight about 0.001 (nearly IDS's argmin), at
    # b = 10 about 0.08. IDS, MC and the NN do not depend on it.
    likelihood_scale: 1.0
    action_dim: 3
    pose_dim: 3
    trunk_channels: [16, 32, 32]
    trunk_kernel_sizes: [5, 5, 3]
    trunk_strides: [2, 2, 1]
    trunk_padding_mode: replicate
    attention_gain: keypoints
    control_hidden: [64, 64]
    test_sampling: optimistic
    lr: 0.001
    lr_schedule: cosine
    lr_final_fraction: 0.1
checkpoint:
  # best-of-N validation loss with z from the prior for every method (val/best_loss uses each
  # method's own test sampling: optimistic z for IDS, prior z for SNN, not comparable)
  monitor: val/best_loss_prior
  mode: min
