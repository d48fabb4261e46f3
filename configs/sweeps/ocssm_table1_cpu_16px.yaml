# Table 1 of the object-centric world-model paper in the regime where discovery leaves the
# table-only state on this machine (docs/results/ocssm_video.md, "Where discovery fails"): the
# simple scene at 16 x 16, PyTorch's default initialisation, Adam 1e-3 (discovery alone leaves the
# table-only state after 4,000-7,000 steps of 16 frames at 1e-3, against about 11,000 at 3e-4),
# batches of 16 clips (the discovery probe's 16 frames a step), GECO C scaled to 256 pixels
# (-6,500 per 32 x 32 frame -> -1,625; the VRNN's -3,500 -> -875). 6,000 steps, H = 1 for the
# first 4,500, then H = 2 and 4.
# Cost here (seed 0, 2 threads): ours 2,346 s mostly alone, OP3-style 3,147 s beside the test suite,
# the VRNN 646 s: about 1.7 h a seed, the 9 children about 5 hours alone.
# Seed-major and resumable (a killed child goes on from its last.ckpt): run it again to continue.
name: ocssm-table1-cpu-16px
base: [configs/ocssm/base.yaml]
overrides:
  data.init_args.image_size: 16
  data.init_args.batch_size: 16
  model.init_args.image_size: 16
  model.init_args.lr: 0.001
  trainer.max_steps: 6000
  trainer.max_epochs: 1000
  trainer.val_check_interval: 500
  trainer.check_val_every_n_epoch: null
  data.init_args.curriculum: [[0, 1], [4500, 2], [5250, 4]]
variants:
  ours:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml]
    overrides: {model.init_args.geco_target: [[0, -1625.0]]}
  op3:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]
    overrides: {model.init_args.geco_target: [[0, -1625.0]]}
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
  - test/copy_last_ssim
  - test/copy_last_psnr
