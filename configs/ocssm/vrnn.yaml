# Conditional VRNN baseline (appendix A.1): no object discovery, one latent per frame, Gaussian
# likelihood with sigma 0.3, trained as a conditional VAE on every frame. Its GECO target is set
# for its own likelihood (sigma 0.3: at most -log(0.3) = 1.20 nats per value, so the slot models'
# C would be out of reach); the paper states one C for all models.
# At Adam 1e-3 (the 16 x 16 sweeps) 2 of 10 seeds lose their encoder in the first few hundred
# steps (every output ELU at -1, the KL at 0; watch train/encoder_spread), 0 of 10 at 3e-4
# (configs/sweeps/ocssm_vrnn_collapse.yaml, docs/results/ocssm_video.md).
trainer:
  logger:
    init_args:
      run_name: ocssm-vrnn
model:
  class_path: lightning_modules.conditional_vrnn.ConditionalVRNN
  init_args:
    latent_dim: 32
    hidden: 128
    image_size: 32
    decoder_channels: 16
    decoder_kernel: 3
    geco_target: [[0, -3500.0]]
    geco_warm_start: 100
    eval_rollouts: 20
