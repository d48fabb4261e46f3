# SNN's temperature on Predict-the-Goal (N = 5): b is the likelihood scale in log r(z) = -L(z) / b,
# L the L1 error of the predicted goal position in units of the image side (targets have radius
# 0.07). SNN's E-step weights the N = 5 samples by softmax(-L / b): small b is nearly IDS's argmin,
# large b nearly plain Monte Carlo's average. IDS does not depend on b (one row beside them).
# Takes about 10 min alone on 2 cores (12 runs of 40-90 s, one after another; measured: 12.6 min for
# 11 runs beside other jobs); resumable (run it again).
name: goal-snn-temperature-cpu
base: [configs/isnn/goal/base.yaml]
variants:
  ids: {configs: [configs/isnn/goal/ids.yaml]}
  snn-b0.05:
    configs: [configs/isnn/goal/snn.yaml]
    overrides: {model.init_args.likelihood_scale: 0.05}
  snn-b0.2:
    configs: [configs/isnn/goal/snn.yaml]
    overrides: {model.init_args.likelihood_scale: 0.2}
  snn-b1:
    configs: [configs/isnn/goal/snn.yaml]
    overrides: {model.init_args.likelihood_scale: 1.0}
seeds: [0, 1, 2]
reference: ids
metrics:
  - test/coverage
  - test/min_dist
  - test/codes_per_object_min
  - test/objects_without_code
  - test/codes_reaching_none
