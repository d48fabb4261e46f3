# Table 1 of the latent MA-AIRL paper on generated highway traffic, CPU scale: the two ablations
# and the full model, with the expert data's statistics logged beside each (test/expert_*).
# Takes 75 min on 2 cores (15 runs of 4-7 min, one after another); resumable (run it again).
name: maairl-table1-cpu
base: [configs/maairl/base.yaml]
variants:
  wo_lstm_latent: {configs: [configs/maairl/wo_lstm_latent.yaml]}
  wo_latent: {configs: [configs/maairl/wo_latent.yaml]}
  w_latent:  # as recorded in docs/results/maairl_traffic.md: q from the state encodings only
    configs: [configs/maairl/w_latent.yaml]
    overrides: {model.init_args.inference_input: states}
seeds: [0, 1, 2, 3, 4]
reference: w_latent
metrics:
  - test/ade_min
  - test/fde_min
  - test/speed_min
  - test/speed_max
  - test/bad_final_rate
  - test/dhw_mean
  - test/ttc_mean
  - test/expert_speed_min
  - test/expert_speed_max
  - test/expert_dhw_mean
  - test/style_r2_desired_speed
