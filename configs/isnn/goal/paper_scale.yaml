# Paper-like scale for a GPU: 64 x 64 images, more data and epochs. Goes after base.yaml.
trainer:
  max_epochs: 50
  accelerator: auto
data:
  init_args:
    image_size: 64
    num_train: 100000
    num_val: 5000
    num_test: 5000
    batch_size: 128
