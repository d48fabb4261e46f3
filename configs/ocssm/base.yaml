# Object-centric world model on BAIR-style pushing video (world-model paper, Table 1), CPU scale:
# trainer and data only; each model class has its own file on top (ssm.yaml for ours and
# OP3-style, then the variant; vrnn.yaml alone):
#   intentlab fit --config configs/ocssm/base.yaml --config configs/ocssm/ssm.yaml --config configs/ocssm/ours.yaml
#   intentlab fit --config configs/ocssm/base.yaml --config configs/ocssm/vrnn.yaml
# Data: generated with MuJoCo in the towel_pick HDF5 layout (data/video-<key>/video.h5); point
# --data.init_args.towel_pick_file at towel_pick_30k_64x64.h5 (with configs/ocssm/paper_scale.yaml) to
# train on BAIR. fit ends with a test: test/ssim_best, test/psnr_best, test/diversity_ssim (best
# of model.eval_rollouts futures) and test/fvd when --model.init_args.i3d_path is given.
#
# CPU scale (2 cores; the paper's scale is paper_scale.yaml): the simple scene (two objects, plain
# table) at 32 x 32, K = 4 slots of 32 dims, 16-channel networks with 3 x 3 decoder kernels,
# I = 3 / 2 refinement steps, 2 context frames and a rollout curriculum 1 -> 2 -> 4 frames,
# J = 5 rollouts, batches of 4 clips, 900 steps; 20 futures per test clip.
seed_everything: 0
trainer:
  max_epochs: 10
  max_steps: 900
  val_check_interval: 150
  limit_val_batches: 10
  accelerator: cpu
  devices: 1
  inference_mode: false        # iterative inference takes gradients at validation and test time
  gradient_clip_val: 5.0       # appendix B.2
  log_every_n_steps: 10
  logger:
    class_path: intentlab.tracking.IntentlabMLFlowLogger
    init_args:
      experiment_name: ocssm-video
data:
  class_path: datamodules.video.VideoDataModule
  init_args:
    episodes: 192
    test_episodes: 16
    frames: 30
    image_size: 32
    simple: true
    action_noise: 0.05
    context: 2
    rollout: 4
    curriculum: [[0, 1], [300, 2], [600, 4]]
    clip_stride: 6
    batch_size: 4
checkpoint:
  monitor: val/nll_per_frame
  mode: min
