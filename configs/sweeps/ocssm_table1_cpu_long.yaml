# Table 1 of the object-centric world-model paper at CPU scale, trained 9 x longer than
# ocssm_table1_cpu.yaml: 8,000 steps, H = 1 for the first 6,000 (the paper also trains mostly at
# H = 1 before the longer rollouts), then H = 2 and 4; the slot models (ours, OP3-style) with the
# authors' small-gain Xavier initialisation, under which ours starts to use its latents after about
# 5,000 steps. The VRNN has no slots and keeps its layers' default initialisation. One seed: about
# 1.5 hours on 2 CPU cores.
name: ocssm-table1-cpu-long
base: [configs/ocssm/base.yaml]
overrides:
  trainer.max_steps: 8000
  trainer.max_epochs: 100
  trainer.val_check_interval: 1000
  trainer.check_val_every_n_epoch: null
  data.init_args.curriculum: [[0, 1], [6000, 2], [7000, 4]]
variants:
  vrnn: {configs: [configs/ocssm/vrnn.yaml]}
  op3: {configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml], overrides: {model.init_args.weight_init: xavier_small}}
  ours: {configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml], overrides: {model.init_args.weight_init: xavier_small}}
seeds: [0]
metrics:
  - test/ssim_best
  - test/psnr_best
  - test/diversity_ssim
  - test/ssim_worst
  - test/copy_last_ssim
