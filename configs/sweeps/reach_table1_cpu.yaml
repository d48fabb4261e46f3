# Table 1 of the I-SNN paper on the simulated reach task, CPU scale: the deterministic network,
# I-SNN trained by IDS and by SNN. Every I-SNN run is evaluated in closed loop with optimistic and
# with prior z on the same 10 configurations x 20 trials (eval/optimistic/*, eval/prior/*);
# eval/* is each method's own choice (IDS: optimistic, SNN: prior, as in the paper).
# The paper's recipe initialises the I-SNN trunk from the trained NN (section 5.2): after this
# sweep, run configs/isnn/reach/ids_pretrained.yaml and snn_pretrained.yaml with
# --model.init_args.init_trunk_from pointing at this sweep's nn checkpoint (README, "MuJoCo reach").
name: reach-table1-cpu
base: [configs/isnn/reach/base.yaml]
variants:
  ids: {configs: [configs/isnn/reach/ids.yaml]}
  nn: {configs: [configs/isnn/reach/nn.yaml]}
  snn: {configs: [configs/isnn/reach/snn.yaml]}
seeds: [0]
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
