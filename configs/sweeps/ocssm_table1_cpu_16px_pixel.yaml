# Table 1 of the object-centric world-model paper in the regime where discovery segments best on
# this machine (docs/results/ocssm_video.md, "Looking for a CPU regime where the slots segment"):
# the likelihood mixing whole pixels (model.mixture: pixel, the paper's p(o | s) = sum_k pi_k
# N(o; mu_k, sigma^2) with o the RGB pixel, as IODINE and GENESIS compute it) instead of each colour
# channel separately (the authors' code, our default, which leaves the coloured objects in no slot);
# K = 5 slots (table, gripper, two objects and one spare); I = 6 refinement steps at t = 0 (the
# authors' 4, the base's 3; discovery alone with I = 6 reaches fg-ARI 0.56 +- 0.03 at step 10,000,
# 3 seeds, against 0.27 +- 0.09 with I = 3) and I = 2 at later frames, as the authors.
# Otherwise the regime of ocssm_table1_cpu_16px.yaml: 16 x 16, PyTorch's default init, Adam 1e-3,
# batches of 16 clips, GECO C = -1,625 per frame. 10,000 steps, the goal's 90 minutes of discovery
# alone on a core: H = 1 to step 8,500, then H = 2 and, from step 9,250, H = 4.
# The VRNN has no slot mixture; it trains as long, on its own likelihood.
# Cost here (one thread a child, two children at a time), measured in this sweep's own runs:
# ours 1.14-1.22 s a step at H = 1, about 1.75 s at H = 2 and 2.3 s at H = 4; OP3-style
# 0.92-1.04 s at H = 1, 1.1 s at H = 2 and 1.3-1.4 s at H = 4; validation about 9 s each 1,000
# steps; over seeds 0-2, ours 3.4-4.6 h and OP3-style 2.6-3.8 h a child to step 10,000 (the
# longest beside the test suite), the VRNN 0.6-1 h; the 9 children about 15 h with
# --workers 2. Seed-major and resumable (a killed child goes on from the newer of its last.ckpt,
# written at every validation, and its resume.ckpt, every 10 minutes): run it again to continue.
name: ocssm-table1-cpu-16px-pixel
base: [configs/ocssm/base.yaml]
overrides:
  data.init_args.image_size: 16
  data.init_args.batch_size: 16
  model.init_args.image_size: 16
  model.init_args.lr: 0.001
  trainer.max_steps: 10000
  trainer.max_epochs: 10000
  trainer.val_check_interval: 1000
  trainer.check_val_every_n_epoch: null
  data.init_args.curriculum: [[0, 1], [8500, 2], [9250, 4]]
variants:
  ours:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml]
    overrides:
      model.init_args.geco_target: [[0, -1625.0]]
      model.init_args.mixture: pixel
      model.init_args.slots: 5
      model.init_args.refinement_steps: [6, 2]
  op3:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]
    overrides:
      model.init_args.geco_target: [[0, -1625.0]]
      model.init_args.mixture: pixel
      model.init_args.slots: 5
      model.init_args.refinement_steps: [6, 2]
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
  - test/filtered_ssim   # the future frames drawn after seeing them: the models' own ceiling
  - test/filtered_psnr
