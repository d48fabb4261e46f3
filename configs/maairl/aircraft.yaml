# Latent multi-agent AIRL on aircraft in terminal airspace (the paper's FAA data set, section 6.3),
# generated with BlueSky around KJFK (datamodules/sims/terminal_airspace.py), CPU scale. Goes on
# top of base.yaml and an ablation file, replacing the data and the agent kind:
#   intentlab fit --config configs/maairl/base.yaml --config configs/maairl/w_latent.yaml \
#     --config configs/maairl/aircraft.yaml
# Point --data.init_args.tracks_dir at a folder of aircraft track files to train on your own
# tracks (columns: datamodules/formats/aircraft_tracks.py).
# test: ADE in 3-D (min over 10 z), FDE on takeoffs only, speed min / max, bad final states (below
# 50 m farther than 5 km from the airport), separation (distance to the nearest other aircraft).
trainer:
  max_epochs: 15
  logger:
    init_args:
      experiment_name: maairl-aircraft
data:
  class_path: datamodules.aircraft.AircraftDataModule
  init_args:
    recordings: 4          # 2 for training, 1 for validation, the last for the test
    duration: 3600.0       # seconds per recording (1 Hz)
    departure_rate: 20.0   # per hour
    arrival_rate: 20.0
    steps: 16              # 16 x 10 s = 160 s per scene
    frame_step: 10
    scene_stride: 3
    batch_size: 8
model:
  init_args:
    agents: aircraft
    context_dim: 4         # the weather: wind east, wind north, visibility, wind speed
    # sigma of pi(a | s, z) over the normalised 10 s step (dx, dy, dz, dvx, dvy, dvz): the paper's
    # unit variance. At base.yaml's 0.1 the policy's mean misses the pilots' actions by 4-12 sigma
    # and D wins through -log pi alone (D(generated) 0.004); at 1, D(generated) 0.16 and
    # D(expert) 0.60; validation ADE does not tell 0.1, 0.3 and 1 apart, 3 is worse
    # (configs/sweeps/maairl_aircraft_policy_std_cpu.yaml, docs/results/maairl_aircraft.md).
    policy_std: 1.0
