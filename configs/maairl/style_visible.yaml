# Traffic in which the drivers' styles show in their trajectories but not in their first state:
# free flow (0.6 vehicles/s) and cars entering at 18-24 m/s whatever their desired speed (25-38),
# so how a driver accelerates tells its desired speed. Measured on these data (test recording,
# linear fit, test/style_r2_trajectory_* and test/style_r2_initial_*): the six trajectory
# summaries explain 74 % of the desired speed's variance, the state at t = 0 only 21 %; at the
# base setting (1.2 vehicles/s, cars entering at their speed) 24 % and 6 %. Goes on top of an
# ablation:
#   intentlab fit --config configs/maairl/base.yaml --config configs/maairl/w_latent.yaml \
#     --config configs/maairl/style_visible.yaml
data:
  init_args:
    flow: 0.6
    entry_speed: [18.0, 24.0]
