# Which of ours' two departures from OP3-style loses the objects in the dynamics of seed 1?
# (docs/results/ocssm_video.md, "Table 1 on flat-lit frames, from the 90-minute discovery".)
# Ours and OP3-style differ in two options only: the prior that starts the refinement of frames
# t >= 1 and sits in its KL (model.discovery_prior: static = the paper's p_O with the learnt
# static sigma_O; dynamics = OP3's p_D) and the rollout loss (model.rollout_objective: best of
# J = 5, the paper's BMR eq., against OP3's mean over J = 1). This 2 x 2 over the same seed-1
# discovery state, 3 restarts a cell (seed_everything 1, 1001, 2001), tells which of the two
# goes with the failure (val/fg_ari_predicted and test/fg_ari_predicted near 0) and which with
# ours' diversity. The ours and op3 cells are ocssm_flat_discovery_restarts.yaml's children
# (reuse: adopted once they have finished there); the two crossed cells are new.
# Cost here with --workers 2: six new children, about 80-100 min each, two at a time: about 5 h
# (the static-prior + mean cell is as cheap as OP3-style, the dynamics-prior + BMR one as dear
# as ours). Resumable: run it again.
name: ocssm-flat-discovery-factorial
base: [configs/ocssm/base.yaml]
reuse: [configs/sweeps/ocssm_flat_discovery_restarts.yaml]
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
variants:
  ours:        # static prior, best of 5
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml]
    restarts: 3
  op3:         # dynamics prior, mean of 1
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]
    restarts: 3
  static-mean: # ours' prior, OP3-style's rollout loss
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/ours.yaml]
    overrides:
      model.init_args.rollout_objective: mean
      model.init_args.train_rollouts: [[0, 1]]
    restarts: 3
  dynamics-best: # OP3-style's prior, ours' BMR
    configs: [configs/ocssm/ssm.yaml, configs/ocssm/op3.yaml]
    overrides:
      model.init_args.rollout_objective: best
      model.init_args.train_rollouts: [[0, 5]]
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
