# Ours / OP3-style at the paper's scale (after paper_scale.yaml): K = 6 slots of 64 dims, I = 4 / 2
# refinement steps (the authors' schedule), 128-unit LSTM / GRU, J = 5 then 10 rollouts for the
# last 25k steps (OP3-style keeps its single rollout: put op3.yaml's train_rollouts after this
# file), C = -25,500 then -26,000; the authors' small-gain Xavier initialisation.
model:
  init_args:
    weight_init: xavier_small
    slots: 6
    latent_dim: 64
    refinement_steps: [4, 2]
    refinement_channels: 32
    hidden: 128
    train_rollouts: [[0, 5], [325000, 10]]
    geco_target: [[0, -25500.0], [200000, -26000.0]]
