# Latent multi-agent AIRL on highway traffic (MA-AIRL paper, Table 1), CPU scale. An ablation file
# goes on top:
#   intentlab fit --config configs/maairl/base.yaml --config configs/maairl/w_latent.yaml
# Data: generated with highway-env in the HighD schema (data/traffic-<key>/NN_*.csv); point
# --data.init_args.highd_dir at HighD's data/ folder to train on the real recordings instead.
# fit ends with a test on the held-out recording: test/ade_min, test/fde_min (best of model.eval_samples futures), the emergent
# statistics (speed, bad final states, DHW, TTC) beside test/expert_*, and test/style_r2_*.
seed_everything: 0
trainer:
  max_epochs: 15
  accelerator: cpu
  devices: 1
  log_every_n_steps: 20
  logger:
    class_path: intentlab.tracking.IntentlabMLFlowLogger
    init_args:
      experiment_name: maairl-traffic
data:
  class_path: datamodules.traffic.TrafficDataModule
  init_args:
    recordings: 5          # 3 for training, 1 for validation (checkpoint selection), the last for the test
    duration: 60.0         # seconds recorded per recording (25 Hz)
    flow: 1.2              # vehicles per second entering the three lanes
    steps: 16              # scene length after downsampling (3.2 s at 5 Hz)
    frame_step: 5          # 25 Hz -> 5 Hz
    scene_stride: 4
    lane_change_fraction: 0.3
    batch_size: 8
model:
  class_path: lightning_modules.latent_ma_airl.LatentMultiAgentAIRL
  init_args:
    hidden: 64
    lr: 0.001
    disc_lr: 0.001
    policy_std: 0.1        # sigma of pi(a | s, z), normalised units: rollouts sample from it and D scores with it
    reconstruction_weight: 1.0
    eval_samples: 10
checkpoint:
  monitor: val/ade_min
  mode: min
