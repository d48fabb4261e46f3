# Figure 7 of the I-SNN paper (IDS vs CVAE as the number of targets N grows) with both methods at
# the same attention gain: gain 1 (the Goal configs' default: z reaches the output through
# attention weights that sum to 1 over the C keypoints) and gain C (model.init_args.attention_gain:
# keypoints, the reach configs' setting). The paper does not state its gain; the comparison
# depends on it, so both panels are reported. CPU scale of configs/isnn/goal/base.yaml.
# Takes about 35 min alone on 2 cores (36 runs of 50-60 s, one after another; measured: 42.5 min with
# the test suite beside part of it); resumable (run it again).
name: goal-figure7-gain-cpu
base: [configs/isnn/goal/base.yaml]
variants:
  ids-gain1:
    configs: [configs/isnn/goal/ids.yaml]
    overrides: {model.init_args.attention_gain: one}
  cvae-gain1:
    configs: [configs/isnn/goal/cvae.yaml]
    overrides: {model.init_args.attention_gain: one}
  ids-gainC:
    configs: [configs/isnn/goal/ids.yaml]
    overrides: {model.init_args.attention_gain: keypoints}
  cvae-gainC:
    configs: [configs/isnn/goal/cvae.yaml]
    overrides: {model.init_args.attention_gain: keypoints}
grid:
  data.init_args.num_targets: [2, 3, 5]
seeds: [0, 1, 2]
metrics:
  - test/coverage
  - test/min_dist
  - test/codes_per_object_min
  - test/objects_without_code
  - test/codes_reaching_none
