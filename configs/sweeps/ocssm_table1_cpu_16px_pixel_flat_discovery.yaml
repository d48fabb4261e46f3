# Table 1 of the object-centric world-model paper on flat-lit frames, the slot models starting from
# the discovery that reaches foreground ARI 0.7 in 90 minutes of this machine
# (docs/results/ocssm_video.md, "One probe alone on both cores for 90 minutes, measured": discovery
# alone, per pixel, K = 5, I = 6, 24,748 steps; 0.718 +- 0.025 over seeds 0-2). Trained from
# scratch, the world models would need about as many steps to segment (discovery inside them
# learns at about the probe's pace per step: on lit frames ours' test fg-ARI is 0.49-0.52 after
# 10,000 steps, the probe's 0.56 +- 0.03 at that step), at 3x the probe's step cost (1.2 s against
# 0.39 s, one thread each, two at a time): some 8 h a slot child here.
# So each slot child starts from that seed's discovery state (model.discovery_from: the decoder,
# refinement network and lambda_0; the dynamics and GECO afresh) and trains the whole model for
# 5,000 steps: H = 1 to step 3,500, then 2 and, from 4,250, 4 (the 750-step H = 2 and H = 4 phases
# of the from-scratch table). Ours and OP3-style start from the same state of each seed. The VRNN
# has no slots and trains from scratch as in ocssm_table1_cpu_16px_pixel_flat.yaml (10,000
# steps), whose VRNN children these are (reuse: a VRNN finished there is adopted, and the reverse).
#
# The discovery states: per seed S (0, 1, 2), one probe run of 24,748 steps (the measured 90
# minutes; seeds 1 and 2 were trained side by side to the same step), about 1.5 h alone here:
#   MUJOCO_GL=egl .venv/bin/intentlab data video --episodes 192 --test_episodes 16 --image_size 16 \
#     --simple true --lighting flat
#   .venv/bin/python scripts/discovery_probe.py --video data/video-<key>/video.h5 \
#     --decoder-first-layer factorised --weight-init pytorch --geco-target -1625 --lr 1e-3 \
#     --mixture pixel --slots 5 --iterations 6 --eval-every 500 --steps 24748 --seed S \
#     --run-name discovery-flat-seedS --resume checkpoints/ocssm-discovery-flat-24748/seedS.pt
# Cost of this sweep here with --workers 2: about 4 h (seed 0, measured beside other work: ours
# 77 min to step 5,000, OP3-style about 60 min, the VRNN 14 min). Seed-major and resumable (a killed child goes on from the newer of its
# last.ckpt and its resume.ckpt, every 10 minutes): run it again to continue.
name: ocssm-table1-cpu-16px-pixel-flat-discovery
base: [configs/ocssm/base.yaml]
reuse: [configs/sweeps/ocssm_table1_cpu_16px_pixel_flat.yaml]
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
      model.init_args.discovery_from: checkpoints/ocssm-discovery-flat-24748/seed{seed}.pt
      trainer.max_steps: 5000
      data.init_args.curriculum: [[0, 1], [3500, 2], [4250, 4]]
  op3:
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]
    overrides:
      model.init_args.geco_target: [[0, -1625.0]]
      model.init_args.mixture: pixel
      model.init_args.slots: 5
      model.init_args.refinement_steps: [6, 2]
      model.init_args.discovery_from: checkpoints/ocssm-discovery-flat-24748/seed{seed}.pt
      trainer.max_steps: 5000
      data.init_args.curriculum: [[0, 1], [3500, 2], [4250, 4]]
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
  - test/fg_ari_mean
  - test/fg_ari_first_frame   # discovery's frame alone (t = 0); the later one starts from the dynamics
  - test/fg_ari_predicted     # the dynamics' one-step prediction of the first future frame
  - test/segment_iou
  - test/segments_found
  - test/copy_last_ssim
  - test/copy_last_psnr
  - test/filtered_ssim
  - test/filtered_psnr
