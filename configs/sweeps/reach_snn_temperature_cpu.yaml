# SNN's temperature b on the simulated reach task (configs/isnn/reach/base.yaml states its units:
# the L1 error of a 10-step window of standardised actions). One NN trunk per seed; IDS and SNN at
# four temperatures all start from it (the paper's recipe, section 5.2), so every method sees
# the same trunk and the seeds sample trunk variance too. snn_pretrained-metres-b1 is the paper's
# literal exp(-L1) with b = 1: L in metres per step (loss_units: data, each axis's error times the
# demonstrations' per-axis action std), i.e. a much softer posterior than b = 1 in standardised units.
# Takes about 115 min a seed on 2 cores (7 runs of 16-18 min alone: the NN, then the six I-SNN
# stages); seed-major and resumable: run it again to continue, one seed at a time if need be.
name: reach-snn-temperature-cpu
base: [configs/isnn/reach/base.yaml]
variants:
  nn: {configs: [configs/isnn/reach/nn.yaml]}
  ids_pretrained:
    configs: [configs/isnn/reach/ids_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
  snn_pretrained-b1:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.likelihood_scale: 1.0}
  snn_pretrained-b3:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.likelihood_scale: 3.0}
  snn_pretrained-b10:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.likelihood_scale: 10.0}
  snn_pretrained-b30:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.likelihood_scale: 30.0}
  snn_pretrained-metres-b1:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.likelihood_scale: 1.0, model.init_args.loss_units: data}
seeds: [0, 1, 2]
reference: ids_pretrained
metrics:
  - eval/optimistic/success_rate
  - eval/prior/success_rate
  - eval/configs_reaching_3
  - eval/prior/mean_distinct_objects
