# Table 1 of the object-centric world-model paper at its scale (GPU; days per run on one GPU).
name: ocssm-table1-paper
base: [configs/ocssm/base.yaml]
variants:
  vrnn: {configs: [configs/ocssm/vrnn.yaml, configs/ocssm/paper_scale.yaml, configs/ocssm/vrnn_paper_scale.yaml]}
  op3: {configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml, configs/ocssm/paper_scale.yaml, configs/ocssm/ssm_paper_scale.yaml, configs/ocssm/op3.yaml]}
  ours: {configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml, configs/ocssm/paper_scale.yaml, configs/ocssm/ssm_paper_scale.yaml]}
seeds: [0]
metrics:
  - test/ssim_best
  - test/psnr_best
  - test/diversity_ssim
  - test/fvd
