# Predict-the-Goal method comparison at N = 5 targets, CPU scale (the README's main job).
name: goal-methods-cpu
base: [configs/isnn/goal/base.yaml]
variants:
  nn: {configs: [configs/isnn/goal/nn.yaml]}
  ids: {configs: [configs/isnn/goal/ids.yaml]}
  snn: {configs: [configs/isnn/goal/snn.yaml]}
  mc: {configs: [configs/isnn/goal/mc.yaml]}
  cvae: {configs: [configs/isnn/goal/cvae.yaml]}
seeds: [0, 1]
reference: ids
metrics: [test/min_dist, test/coverage]
