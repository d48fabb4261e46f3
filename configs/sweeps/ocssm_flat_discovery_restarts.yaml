# Is ours' dynamics failure in seed 1 of the flat discovery-started Table 1 the method or the draw?
# (docs/results/ocssm_video.md, "Table 1 on flat-lit frames, from the 90-minute discovery": ours'
# seed 1 draws no object in any future frame, its one-step prediction one segment, where
# OP3-style from the same discovery state learnt its dynamics.) Three restarts each of ours and
# OP3-style from that same seed-1 discovery state: restart r trains with seed_everything =
# 1 + 1000 r (its own initial dynamics and its own draws), everything else as in
# ocssm_table1_cpu_16px_pixel_flat_discovery.yaml, whose seed-1 children are restart 0 here
# (reuse: adopted, not trained again). val/fg_ari_predicted (the last validation's) says per run
# whether the dynamics carry the objects (near 0: they lose them).
# Cost here with --workers 2: the four new children, about 80 min each alone and 100 min two at a
# time (ours-seed1 ran 121 min beside other work): about 3.5 h. Resumable: run it again.
name: ocssm-flat-discovery-restarts
base: [configs/ocssm/base.yaml]
reuse: [configs/sweeps/ocssm_table1_cpu_16px_pixel_flat_discovery.yaml]
overrides:
  data.init_args.image_size: 16
  data.init_args.batch_size: 16
  data.init_args.lighting: flat
  model.init_args.image_size: 16
  model.init_args.lr: 0.001
  trainer.max_steps: 5000
  trainer.max_epochs: 10000
  trainer.val_check_interval: 1000
  trainer.check_val_every_n_epoch: null
  data.init_args.curriculum: [[0, 1], [3500, 2], [4250, 4]]
  model.init_args.geco_target: [[0, -1625.0]]
  model.init_args.mixture: pixel
  model.init_args.slots: 5
  model.init_args.refinement_steps: [6, 2]
  model.init_args.discovery_from: checkpoints/ocssm-discovery-flat-24748/seed{seed}.pt
variants:
  ours:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml]
    restarts: 3
  op3:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]
    restarts: 3
seeds: [1]
reference: ours
metrics:
  - test/ssim_best
  - test/psnr_best
  - test/diversity_ssim
  - test/filtered_ssim
  - test/fg_ari
  - test/fg_ari_first_frame
  - val/fg_ari_predicted   # the last validation's: near 0 when the dynamics lose the objects
  - test/fg_ari_predicted
  - test/copy_last_ssim
