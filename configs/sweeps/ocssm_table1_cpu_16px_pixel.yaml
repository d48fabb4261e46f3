# Table 1 of the object-centric world-model paper with the likelihood mixing whole pixels
# (model.mixture: pixel, the paper's p(o | s) = sum_k pi_k N(o; mu_k, sigma^2) with o the RGB pixel,
# as IODINE and GENESIS compute it) instead of each colour channel separately (the authors' code,
# our default). With the per-channel mixture, discovery explains the coloured objects' pixels with
# uniform "palette" slots, channel by channel, and no object gets a slot (docs/results/ocssm_video.md,
# "Why the objects stay unmodelled"); with the per-pixel mixture discovery alone gives the objects
# slots of their own, from about step 9,000 of 16 frames at Adam 1e-3.
# Otherwise the regime of ocssm_table1_cpu_16px.yaml (16 x 16, PyTorch's default init, Adam 1e-3,
# batches of 16 clips, GECO C = -1,625 per frame), trained longer because the per-pixel mixture
# leaves the table-only state later: 20,000 steps, H = 1 for the first 17,000, then H = 2 and 4.
# The VRNN has no slot mixture; it trains as long, on its own likelihood.
# Cost here (estimated from the 6,000-step sweep's 0.39 s a step for ours, 0.3 for OP3-style, 0.1 for
# the VRNN, one thread each, two children at a time): ours about 2.2 h, OP3-style 1.7 h, the VRNN
# 0.6 h a seed; the 9 children about 7 h with --workers 2. Seed-major and resumable (a killed child
# goes on from its last.ckpt): run it again to continue.
name: ocssm-table1-cpu-16px-pixel
base: [configs/ocssm/base.yaml]
overrides:
  data.init_args.image_size: 16
  data.init_args.batch_size: 16
  model.init_args.image_size: 16
  model.init_args.lr: 0.001
  trainer.max_steps: 20000
  trainer.max_epochs: 10000
  trainer.val_check_interval: 1000
  trainer.check_val_every_n_epoch: null
  data.init_args.curriculum: [[0, 1], [17000, 2], [18500, 4]]
variants:
  ours:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml]
    overrides: {model.init_args.geco_target: [[0, -1625.0]], model.init_args.mixture: pixel}
  op3:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]
    overrides: {model.init_args.geco_target: [[0, -1625.0]], model.init_args.mixture: pixel}
  vrnn:
    configs: [configs/ocssm/vrnn.yaml]
    overrides: {model.init_args.geco_target: [[0, -875.0]]}
seeds: [0, 1, 2]
reference: ours
metrics:
  - test/ssim_best
  - test/psnr_best
  - test/diversity_ssim
  - test/fg_ari
  - test/segment_iou
  - test/segments_found
  - test/copy_last_ssim
  - test/copy_last_psnr
