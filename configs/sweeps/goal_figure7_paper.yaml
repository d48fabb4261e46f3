# Figure 7 of the I-SNN paper: IDS vs CVAE as the number of targets grows, paper-like scale.
name: goal-figure7-paper
base: [configs/isnn/goal/base.yaml, configs/isnn/goal/paper_scale.yaml]
variants:
  ids: {configs: [configs/isnn/goal/ids.yaml]}
  cvae: {configs: [configs/isnn/goal/cvae.yaml]}
  cvae-no-anneal: {configs: [configs/isnn/goal/cvae.yaml], overrides: {model.init_args.kl_anneal_steps: 0}}
grid:
  data.init_args.num_targets: [2, 3, 5]
seeds: [0, 1, 2]
metrics: [test/min_dist, test/coverage]
