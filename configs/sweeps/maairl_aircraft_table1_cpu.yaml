# Table 1's FAA columns at CPU scale on generated terminal-airspace traffic (BlueSky, KJFK;
# configs/maairl/aircraft.yaml): the three models, 3 seeds. ADE in 3-D and min over 10 z, FDE on
# takeoffs only, speed min / max, bad final states (below 50 m farther than 5 km from the airport),
# separation (distance to the nearest other aircraft), style R2 of the pilots' styles from z, and
# where the reward puts the pilot's next position (test/reward_path_percentile, Figure 6's reading).
# The policy's sigma is aircraft.yaml's (1, the paper's unit variance; chosen by
# maairl_aircraft_policy_std_cpu.yaml).
# Takes about 15 min alone on 2 cores (9 runs of 1.5-2 min, one after another, plus generating the
# 4 recordings once, about 30 s); resumable (run it again).
name: maairl-aircraft-table1-cpu
base: [configs/maairl/base.yaml]
variants:
  wo_lstm_latent: {configs: [configs/maairl/wo_lstm_latent.yaml, configs/maairl/aircraft.yaml]}
  wo_latent: {configs: [configs/maairl/wo_latent.yaml, configs/maairl/aircraft.yaml]}
  w_latent: {configs: [configs/maairl/w_latent.yaml, configs/maairl/aircraft.yaml]}
seeds: [0, 1, 2]
reference: w_latent
metrics:
  - test/ade_min
  - test/fde_min
  - test/speed_min
  - test/speed_max
  - test/bad_final_rate
  - test/inter_agent_distance_mean
  - test/separation_mean
  - test/expert_speed_min
  - test/expert_speed_max
  - test/expert_inter_agent_distance_mean
  - test/expert_separation_mean
  - test/style_r2_climb_rate
  - test/style_r2_turn_point
  - test/style_r2_speed_scale
  - test/reward_path_percentile
  - train/d_generated_epoch
  - train/d_expert_epoch
