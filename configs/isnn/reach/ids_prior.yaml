# IDS evaluated with z from the prior instead of the optimistic buffer (Table 1 ablation).
trainer:
  logger:
    init_args:
      run_name: reach-ids-prior
model:
  init_args:
    objective: ids
    test_sampling: prior
