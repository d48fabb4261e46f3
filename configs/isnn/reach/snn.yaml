# I-SNN trained by the SNN generalized EM on the reach task; use after base.yaml. The paper found
# prior sampling better than optimistic sampling for SNN (section 5.2).
trainer:
  logger:
    init_args:
      run_name: reach-snn
model:
  init_args:
    objective: snn
    test_sampling: prior
