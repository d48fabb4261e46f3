# The conditional VRNN of the per-pixel Table 1 (ocssm_table1_cpu_16px_pixel.yaml) at Adam 3e-4
# beside the table's 1e-3, 3 seeds each, to step 10,000: at 1e-3 2 of 10 seeds lose their encoder
# in the first few hundred steps (ocssm_vrnn_collapse.yaml), at 3e-4 none of 10, but the working
# seeds are behind at step 600. Does 3e-4 end as accurate? The 1e-3 children have the Table 1
# children's settings and seeds and are adopted from that sweep (reuse), so 3 runs train.
# Cost here: about 35 min a child alone on a core, the 3 about 1.2 h with --workers 2.
name: ocssm-table1-vrnn-lr
reuse: [configs/sweeps/ocssm_table1_cpu_16px_pixel.yaml]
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
  vrnn:
    configs: [configs/ocssm/vrnn.yaml]
    overrides: {model.init_args.geco_target: [[0, -875.0]]}
  vrnn-lr3e-4:
    configs: [configs/ocssm/vrnn.yaml]
    overrides: {model.init_args.geco_target: [[0, -875.0]], model.init_args.lr: 0.0003}
seeds: [0, 1, 2]
reference: vrnn
metrics:
  - test/ssim_best
  - test/psnr_best
  - test/diversity_ssim
  - test/copy_last_ssim
  - test/filtered_ssim
  - test/filtered_psnr
