# The VRNN at the paper's scale (after paper_scale.yaml): z of 64, 256-unit networks and LSTM;
# GECO target for its sigma = 0.3 likelihood at 64 x 64 (at most 12,288 x 1.20 = 14,795 nats).
model:
  init_args:
    latent_dim: 64
    hidden: 256
    geco_target: [[0, -14000.0]]
