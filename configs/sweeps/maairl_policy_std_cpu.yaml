# The policy's sigma on the highway, in the style-visible traffic (configs/maairl/style_visible.yaml),
# the full model, 15 epochs of Algorithm 1, 3 seeds. sigma is the std of pi(a | s, z) over the
# normalised action (a - mean) / std, per axis of (dx, dy, dvx, dvy) over one 0.2 s step: the
# rollouts sample from it and D scores with it (eq. 11). The paper states unit variance and no
# units; base.yaml's 0.1 is a choice. At 0.1 a trained policy's mean misses the expert's lateral
# actions by about 6 sigma (lane-change onsets; scripts/policy_density_probe.py), so -log pi(a_E)
# alone separates them from the generator's draws. Does a wider sigma give D a lane-change signal
# and z lane-change modes (the paper's Figure 3 reading)? Selection on val/ade_min.
# Takes about 20 min alone on 2 cores (measured: 9 runs of 133-136 s, one after another); resumable (run it
# again).
name: maairl-policy-std-cpu
base: [configs/maairl/base.yaml, configs/maairl/style_visible.yaml, configs/maairl/w_latent.yaml]
variants:
  std_0.1:
    overrides: {model.init_args.policy_std: 0.1}
  std_0.3:
    overrides: {model.init_args.policy_std: 0.3}
  std_1:
    overrides: {model.init_args.policy_std: 1.0}
seeds: [0, 1, 2]
reference: std_0.1
metrics:
  - val/ade_min
  - test/ade_min
  - test/fde_min
  - test/ade_posterior
  - test/lane_change_rate
  - test/expert_lane_change_rate
  - test/lane_change_recall_posterior
  - test/lane_change_both_modes
  - test/style_r2_desired_speed
  - test/bad_final_rate
  - test/reward_lane_contrast
  - train/d_generated_epoch
  - train/d_expert_epoch
