# Table 1 of the object-centric world-model paper on generated pushing video, CPU scale: ours
# (BMR, separate variances) vs OP3-style vs the conditional VRNN.
name: ocssm-table1-cpu
base: [configs/ocssm/base.yaml]
variants:
  vrnn: {configs: [configs/ocssm/vrnn.yaml]}
  op3: {configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]}
  ours: {configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml]}
seeds: [0, 1, 2]
metrics:
  - test/ssim_best
  - test/psnr_best
  - test/diversity_ssim
  - test/ssim_worst
