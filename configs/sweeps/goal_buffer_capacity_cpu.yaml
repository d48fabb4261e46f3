# The optimistic buffer's capacity K (model.init_args.buffer_size) on Predict-the-Goal, N = 5: IDS
# pushes the best z of each of the 64 images of a batch, so K = 1,000 holds the best z of the last
# ~16 optimiser steps, K = 100 of the last 1.6, K = 10,000 of the last ~156 (of 3,130). The
# ids-prior row is the same training evaluated with z from the prior (no buffer).
# Takes about 10 min on 2 cores (12 runs of 42-55 s, one after another; measured: 9.7 min alone);
# resumable (run it again).
name: goal-buffer-capacity-cpu
base: [configs/isnn/goal/base.yaml, configs/isnn/goal/ids.yaml]
variants:
  ids-prior: {overrides: {model.init_args.test_sampling: prior}}
  ids-K100: {overrides: {model.init_args.buffer_size: 100}}
  ids-K1000: {overrides: {model.init_args.buffer_size: 1000}}
  ids-K10000: {overrides: {model.init_args.buffer_size: 10000}}
seeds: [0, 1, 2]
reference: ids-K1000
metrics:
  - test/coverage
  - test/min_dist
  - test/codes_per_object_min
  - test/objects_without_code
