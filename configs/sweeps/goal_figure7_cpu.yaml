# Figure 7 of the I-SNN paper: IDS vs CVAE as the number of targets grows, CPU scale.
name: goal-figure7-cpu
base: [configs/isnn/goal/base.yaml]
variants:
  ids: {configs: [configs/isnn/goal/ids.yaml]}
  cvae: {configs: [configs/isnn/goal/cvae.yaml]}
grid:
  data.init_args.num_targets: [2, 3, 5]
seeds: [0, 1]
metrics: [test/min_dist, test/coverage]
