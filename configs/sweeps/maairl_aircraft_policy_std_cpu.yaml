# The policy's sigma on the aircraft scenes (configs/maairl/aircraft.yaml), the full model, 3 seeds.
# sigma is the std of pi(a | s, z) over the normalised action (a - mean) / std, per axis of
# (dx, dy, dz, dvx, dvy, dvz) over one 10 s step: the rollouts sample from it and D scores with it
# (eq. 11). The paper states unit variance and no units; base.yaml's 0.1 was set on the highway.
# When the policy's mean misses the expert's action by many sigma (on aircraft 4-12 sigma per axis
# at 0.1, scripts/policy_density_probe.py), -log pi(a_E) alone separates expert from generated and
# D saturates (D(generated) below 0.01 from the first epoch). Selection on val/ade_min.
# Takes about 20 min alone on 2 cores (measured: 12 runs of 92-107 s, one after another); resumable (run
# it again).
name: maairl-aircraft-policy-std-cpu
base: [configs/maairl/base.yaml, configs/maairl/w_latent.yaml, configs/maairl/aircraft.yaml]
variants:
  std_0.1:
    overrides: {model.init_args.policy_std: 0.1}
  std_0.3:
    overrides: {model.init_args.policy_std: 0.3}
  std_1:
    overrides: {model.init_args.policy_std: 1.0}
  std_3:
    overrides: {model.init_args.policy_std: 3.0}
seeds: [0, 1, 2]
reference: std_0.1
metrics:
  - val/ade_min
  - test/ade_min
  - test/fde_min
  - test/ade_posterior
  - test/speed_min
  - test/speed_max
  - test/bad_final_rate
  - test/reward_path_percentile
  - train/d_generated_epoch
  - train/d_expert_epoch
  - train/kl_epoch
