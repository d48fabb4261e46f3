# HighD density (the paper's scenes hold 10-100 vehicles): 2.5 vehicles/s into the three lanes of
# an 800 m section keeps about 61 vehicles alive (measured; a 400 m section saturates at 35). Goes
# after base.yaml and before an ablation file. The encoders attend to the 8 nearest vehicles (as
# HighD's 8 neighbour columns), so a step costs O(N), not O(N^2). The run in
# docs/results/maairl_traffic.md predates recompute_encodings (same maths, more memory).
data:
  init_args:
    flow: 2.5
    section_length: 800.0
    batch_size: 4
model:
  init_args:
    neighbours: 8
    # the same gradients with less memory (1.34 instead of 1.69 GiB a step at 100 agents)
    recompute_encodings: true
