# Latent MA-AIRL where the drivers' styles show in their trajectories (configs/maairl/style_visible.yaml:
# free flow, cars entering at 18-24 m/s whatever their desired speed): Table 1's three models,
# and the full model twice, with q(z | tau) reading the state encodings only (the earlier
# default) and the states with the actions (tau = {(s_t, a_t)}). test/style_r2_trajectory_* is
# what the recorded trajectories show of each style (the ceiling for z), test/style_r2_initial_*
# what the first state already shows (what the policy knows without z).
# Takes about 30 min alone on 2 cores (12 runs of 1.5-2.5 min, one after another; measured: 38 min
# with other jobs beside the first runs); resumable (run it again).
name: maairl-style-visible-cpu
base: [configs/maairl/base.yaml, configs/maairl/style_visible.yaml]
variants:
  wo_lstm_latent: {configs: [configs/maairl/wo_lstm_latent.yaml]}
  wo_latent: {configs: [configs/maairl/wo_latent.yaml]}
  w_latent_states:
    configs: [configs/maairl/w_latent.yaml]
    overrides: {model.init_args.inference_input: states}
  w_latent:
    configs: [configs/maairl/w_latent.yaml]
    overrides: {model.init_args.inference_input: states_actions}
seeds: [0, 1, 2]
reference: w_latent
metrics:
  - test/ade_min
  - test/fde_min
  - test/ade_posterior
  - test/speed_min
  - test/speed_max
  - test/bad_final_rate
  - test/lane_change_rate
  - test/expert_lane_change_rate
  - test/lane_change_both_modes
  - test/style_r2_desired_speed
  - test/style_r2_trajectory_desired_speed
  - test/style_r2_initial_desired_speed
