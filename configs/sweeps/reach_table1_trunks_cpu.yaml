# Table 1 of the I-SNN paper on the simulated reach task with enough runs to order the methods:
# 2 NN trunks (seeds 0, 1) x 3 I-SNN seeds per trunk (restarts: seed_everything = trunk seed +
# 1000 r), every I-SNN stage starting from its trunk's best checkpoint (best.ckpt; the paper's recipe,
# section 5.2). Methods: IDS; SNN at b = 1 in standardised units (nearly a hard max: the
# configs' default) and at b = 1 on L in metres per step (the paper's literal exp(-L1), a soft
# posterior: loss_units: data); and the IDS / SNN pair once more with attention gain 1 (the gain
# reorders IDS and the CVAE on Predict-the-Goal). Checkpoints are selected on
# val/best_loss_prior, the same z distribution (the prior) for every method.
# The report's Welch p-values (against ids_pretrained) treat the 6 runs of a method as
# independent; the 3 restarts of one trunk are not, so the report adds the difference per trunk
# (mean over its restarts) with a paired t-test over the 2 trunks.
# The NN trunks and the restart-0 children of ids_pretrained, snn_pretrained-b1 and
# snn_pretrained-metres-b1 have the same settings and seeds as children of the temperature sweep:
# once that sweep has finished them they are adopted from it (reuse), so 24 of the 32 runs train.
# Cost here: 16-18 min a run alone (2 threads) or about 25-30 min two at a time (--workers 2):
# about 7 h on the 2 cores. Seed-major and resumable: run it again to continue;
# --only ids_pretrained,snn_pretrained-b1 runs that comparison (both trunks) first.
name: reach-table1-trunks-cpu
reuse: [configs/sweeps/reach_snn_temperature_cpu.yaml]
base: [configs/isnn/reach/base.yaml]
variants:
  nn: {configs: [configs/isnn/reach/nn.yaml]}
  ids_pretrained:
    configs: [configs/isnn/reach/ids_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    restarts: 3
  snn_pretrained-b1:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    restarts: 3
  snn_pretrained-metres-b1:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.loss_units: data}
    restarts: 3
  ids_pretrained-gain1:
    configs: [configs/isnn/reach/ids_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.attention_gain: one}
    restarts: 3
  snn_pretrained-b1-gain1:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
    overrides: {model.init_args.attention_gain: one}
    restarts: 3
seeds: [0, 1]
reference: ids_pretrained
metrics:
  - eval/optimistic/success_rate
  - eval/prior/success_rate
  - eval/configs_reaching_3
  - eval/prior/configs_reaching_3
  - eval/codes_reaching_none
  - test/best_loss_prior
