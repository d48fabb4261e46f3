# The object-centric SSM at the CPU scale (after base.yaml; a variant file, ours.yaml or op3.yaml,
# goes on top): K = 4 slots of 32 dims, 16-channel networks with 3 x 3 decoder kernels,
# I = 3 / 2 refinement steps, J = 5 rollouts, 20 futures per test clip.
model:
  class_path: lightning_modules.object_centric_ssm.ObjectCentricSSM
  init_args:
    slots: 4
    latent_dim: 32
    image_size: 32
    refinement_steps: [3, 2]
    decoder_channels: 16
    decoder_kernel: 3
    refinement_channels: 16
    refinement_kernel: 3
    hidden: 64
    train_rollouts: [[0, 5]]
    geco_target: [[0, -6500.0]]   # the paper's -26,000 per 64 x 64 frame, per 32 x 32 frame
    geco_warm_start: 100
    eval_rollouts: 20
