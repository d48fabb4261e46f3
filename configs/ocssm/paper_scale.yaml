# The paper's scale (GPU), shared by all three models: 64 x 64 frames of the full scene (3-5
# objects), the curriculum of appendix B.2 (1 rollout frame for 200k steps, then 3, 5, 8 for 50k
# each), 32-channel 5 x 5 decoders, 100 futures per test clip. Add the model's own paper-scale
# file after it:
#   intentlab fit --config configs/ocssm/base.yaml --config configs/ocssm/ssm.yaml --config configs/ocssm/ours.yaml \
#     --config configs/ocssm/paper_scale.yaml --config configs/ocssm/ssm_paper_scale.yaml
# (VRNN: vrnn.yaml ... vrnn_paper_scale.yaml). With a real towel_pick file add
# --data.init_args.towel_pick_file towel_pick_30k_64x64.h5.
trainer:
  max_steps: 350000
  max_epochs: null
  val_check_interval: 5000
  limit_val_batches: 50
  accelerator: auto
data:
  init_args:
    episodes: 4096
    test_episodes: 256
    image_size: 64
    simple: false
    rollout: 8
    curriculum: [[0, 1], [200000, 3], [250000, 5], [300000, 8]]
    clip_stride: 1
    batch_size: 16
model:
  init_args:
    image_size: 64
    decoder_channels: 32
    decoder_kernel: 5
    geco_warm_start: 3000
    eval_rollouts: 100
