# Table 1 of the object-centric world-model paper on flat-lit frames (data.lighting: flat: ambient
# light only, so that a segment differs from its neighbours in colour and not in shading), the
# frames on which discovery alone reaches foreground ARI 0.7 on this machine
# (docs/results/ocssm_video.md, "One probe alone on both cores for 90 minutes, measured": 0.718 +-
# 0.025 at step 24,748, 3 seeds; 0.58 at most on the default lit frames).
# Everything else is ocssm_table1_cpu_16px_pixel.yaml (per-pixel mixture, K = 5, I = [6, 2],
# 16 x 16, Adam 1e-3, batches of 16, GECO C = -1,625 per frame, 10,000 steps with H = 1 -> 2 -> 4),
# so that the two sweeps differ in the lighting alone; that file's header gives the reasons.
# Cost here: as that sweep's, about 15 h for the 9 children with --workers 2 (ours 3.4-4.6 h,
# OP3-style 2.6-3.8 h, the VRNN 0.6-1 h a child). Seed-major and resumable (a killed child goes
# on from the newer of its last.ckpt, written at every validation, and its resume.ckpt, every
# 10 minutes): run it again to continue. A child's folder and run are keyed by the hash of its
# whole resolved config, defaults included, so a model option added later (model.discovery_from)
# starts the children afresh: the first 2 h of ours-seed0 / op3-seed0 (steps 3,000 / 4,000,
# folders *-f0af96ba, *-3b01c1d8) are not resumed.
name: ocssm-table1-cpu-16px-pixel-flat
base: [configs/ocssm/base.yaml]
# its VRNN children are ocssm_table1_cpu_16px_pixel_flat_discovery.yaml's: one finished there is adopted
reuse: [configs/sweeps/ocssm_table1_cpu_16px_pixel_flat_discovery.yaml]
overrides:
  data.init_args.image_size: 16
  data.init_args.batch_size: 16
  data.init_args.lighting: flat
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
