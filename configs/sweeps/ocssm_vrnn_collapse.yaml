# How often does the conditional VRNN baseline (appendix A.1) collapse at the start, its encoder
# dead (every output ELU saturated at -1, no frame reaching the posterior or the LSTM, the KL at 0)?
# One seed of the per-pixel Table 1 sweep did (docs/results/ocssm_video.md, "Table 1 per pixel").
# The VRNN exactly as in ocssm_table1_cpu_16px_pixel.yaml (16 x 16, batches of 16, GECO C = -875,
# the same curriculum), trained for its first 600 steps only, where the collapse shows (that seed's
# KL was at 0.1-0.2 from step 170 on; the other seeds' at 5-15 nats by step 300), at the sweep's
# Adam 1e-3 and at 3e-4, 10 seeds each. Seeds 0-2 at 1e-3 repeat the Table 1 children's first
# 600 steps. Read train/encoder_spread (0: collapsed), train/kl and val/nll_per_frame at step 600;
# no test. Cost here: about 2.5 min a child, the 20 children 38 min with --workers 2 (the first
# third beside the test suite). Result: 2 of 10 collapse at 1e-3, 0 of 10 at 3e-4.
name: ocssm-vrnn-collapse
base: [configs/ocssm/base.yaml, configs/ocssm/vrnn.yaml]
overrides:
  data.init_args.image_size: 16
  data.init_args.batch_size: 16
  model.init_args.image_size: 16
  model.init_args.geco_target: [[0, -875.0]]
  trainer.max_steps: 600
  trainer.max_epochs: 10000
  trainer.val_check_interval: 300
  trainer.check_val_every_n_epoch: null
  data.init_args.curriculum: [[0, 1], [8500, 2], [9250, 4]]
  test_after_fit: false
variants:
  lr1e-3:
    overrides: {model.init_args.lr: 0.001}
  lr3e-4:
    overrides: {model.init_args.lr: 0.0003}
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
reference: lr1e-3
metrics:
  - train/encoder_spread
  - train/kl
  - train/nll_per_frame
  - val/nll_per_frame
