# The paper's scale (GPU): 64 x 64 frames, K = 6 slots of 64 dims, 32-channel networks, I = 4 / 2,
# J = 5 then 10 rollouts, the curriculum of appendix B.2 (1 rollout frame for 200k steps, then 3,
# 5, 8 for 50k each), C = -25,500 then -26,000, 100 futures per test clip. Put it after a model
# file; with a real towel_pick file add --data.init_args.h5_path towel_pick_30k_64x64.h5.
trainer:
  max_steps: 350000
  max_epochs: null
  accelerator: auto
data:
  init_args:
    episodes: 4096
    test_episodes: 256
    image_size: 64
    simple: false
    rollout: 8
    curriculum: [[0, 1], [200000, 3], [250000, 5], [300000, 8]]
    clip_stride: 1
    batch_size: 16
model:
  init_args:
    slots: 6
    latent_dim: 64
    image_size: 64
    refinement_steps: [4, 2]
    decoder_channels: 32
    decoder_kernel: 5
    refinement_channels: 32
    hidden: 128
    train_rollouts: [[0, 5], [325000, 10]]
    geco_target: [[0, -25500.0], [200000, -26000.0]]
    geco_warm_start: 3000
    eval_rollouts: 100
