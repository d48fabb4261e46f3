# Predict-the-Goal method comparison at N = 5 targets, paper-like scale (64 x 64, for a GPU).
name: goal-methods-paper
base: [configs/isnn/goal/base.yaml, configs/isnn/goal/paper_scale.yaml]
variants:
  nn: {configs: [configs/isnn/goal/nn.yaml]}
  ids: {configs: [configs/isnn/goal/ids.yaml]}
  snn: {configs: [configs/isnn/goal/snn.yaml]}
  mc: {configs: [configs/isnn/goal/mc.yaml]}
  cvae: {configs: [configs/isnn/goal/cvae.yaml]}
seeds: [0, 1, 2]
reference: ids
metrics: [test/min_dist, test/coverage]
