# Table 1 of the latent MA-AIRL paper at CPU scale with the stabilised Algorithm 1
# (configs/maairl/stabilised.yaml: label smoothing, R1, free bits, bounded reward, D every 2nd
# iteration); otherwise the same
# runs as maairl_table1_cpu.yaml.
name: maairl-table1-stabilised-cpu
base: [configs/maairl/base.yaml, configs/maairl/stabilised.yaml]
variants:
  wo_lstm_latent: {configs: [configs/maairl/wo_lstm_latent.yaml]}
  wo_latent: {configs: [configs/maairl/wo_latent.yaml]}
  w_latent:  # as recorded: q from the state encodings only
    configs: [configs/maairl/w_latent.yaml]
    overrides: {model.init_args.inference_input: states}
seeds: [0, 1, 2]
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
