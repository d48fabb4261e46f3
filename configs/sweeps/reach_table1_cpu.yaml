# Table 1 of the I-SNN paper on the simulated reach task, CPU scale: the deterministic network,
# I-SNN trained by IDS and by SNN. Every I-SNN run is evaluated in closed loop with optimistic and
# with prior z on the same 10 configurations x 20 trials (eval/optimistic/*, eval/prior/*);
# eval/* is each method's own choice (IDS: optimistic, SNN: prior, as in the paper).
# The *_pretrained variants follow the paper's recipe (section 5.2): their conv trunk starts from
# the nn child's best checkpoint by its monitor (best.ckpt, same seed), so they run after it.
name: reach-table1-cpu
base: [configs/isnn/reach/base.yaml]
variants:
  ids: {configs: [configs/isnn/reach/ids.yaml]}
  nn: {configs: [configs/isnn/reach/nn.yaml]}
  snn: {configs: [configs/isnn/reach/snn.yaml]}
  ids_pretrained:
    configs: [configs/isnn/reach/ids_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
  snn_pretrained:
    configs: [configs/isnn/reach/snn_pretrained.yaml]
    checkpoints: {model.init_args.init_trunk_from: nn}
seeds: [0]
reference: ids
metrics:
  - eval/success_rate
  - eval/configs_reaching_0
  - eval/configs_reaching_1
  - eval/configs_reaching_2
  - eval/configs_reaching_3
  - eval/optimistic/success_rate
  - eval/prior/success_rate
  - eval/prior/mean_distinct_objects
  - test/best_loss
