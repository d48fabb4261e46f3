import math

import torch

from lightning_modules.components.intention_attention import IntentionAttention
from lightning_modules.components.intention_policy_net import IntentionPolicyNet
from lightning_modules.components.intention_prior import IntentionPrior
from lightning_modules.components.spatial_softmax import SpatialSoftmax


def test_spatial_softmax_matches_hand_computed_coordinates_on_non_square_map():
    # 2 x 3 map (H=2, W=3); pixel centres x in {-2/3, 0, 2/3}, y in {-1/2, 1/2}
    logits = torch.tensor(
        [[[math.log(1.0), math.log(2.0), math.log(1.0)], [math.log(4.0), 0.0, 0.0]]]
    )
    features = logits.unsqueeze(0)  # [1, 1, 2, 3]
    # probabilities = [[1, 2, 1], [4, 1, 1]] / 10
    expected_x = (1 * (-2 / 3) + 2 * 0 + 1 * (2 / 3) + 4 * (-2 / 3) + 1 * 0 + 1 * (2 / 3)) / 10
    expected_y = ((1 + 2 + 1) * (-0.5) + (4 + 1 + 1) * 0.5) / 10
    out = SpatialSoftmax()(features)
    assert out.shape == (1, 1, 2)
    torch.testing.assert_close(out[0, 0], torch.tensor([expected_x, expected_y]))


def test_spatial_softmax_peak_lands_on_the_peak_pixel_and_temperature_sharpens():
    features = torch.zeros(1, 2, 4, 6)
    features[0, 0, 3, 1] = 50.0  # row 3 of 4, column 1 of 6
    features[0, 1, 0, 5] = 1.0
    soft = SpatialSoftmax(temperature=1.0)(features)
    torch.testing.assert_close(soft[0, 0], torch.tensor([(2 * 1 + 1) / 6 - 1, (2 * 3 + 1) / 4 - 1]))
    sharp = SpatialSoftmax(temperature=0.01)(features)
    torch.testing.assert_close(
        sharp[0, 1], torch.tensor([(2 * 5 + 1) / 6 - 1, (2 * 0 + 1) / 4 - 1])
    )
    assert sharp[0, 1, 0] > soft[0, 1, 0]  # a lower temperature moves the estimate towards the peak


def test_learnable_temperature_receives_gradient():
    layer = SpatialSoftmax(temperature=0.5, learnable_temperature=True)
    layer(torch.randn(2, 3, 5, 7)).sum().backward()
    assert layer.log_temperature.grad is not None and layer.log_temperature.grad.abs() > 0
    assert torch.isclose(layer.temperature, torch.tensor(0.5))


def test_intention_attention_weights_are_a_softmax_that_scales_each_keypoint():
    torch.manual_seed(0)
    attention = IntentionAttention(intention_dim=5, num_keypoints=4)
    keypoints = torch.randn(3, 4, 2)
    z = torch.randn(3, 5)
    modulated, weights = attention(keypoints, z)
    torch.testing.assert_close(weights.sum(-1), torch.ones(3))
    torch.testing.assert_close(modulated, keypoints * weights.unsqueeze(-1))
    # gain="keypoints": C * softmax, so uniform attention (zero logits) passes keypoints unchanged
    scaled = IntentionAttention(intention_dim=5, num_keypoints=4, gain="keypoints")
    torch.nn.init.zeros_(scaled.logits[-1].weight)
    torch.nn.init.zeros_(scaled.logits[-1].bias)
    unchanged, uniform = scaled(keypoints, z)
    torch.testing.assert_close(uniform, torch.full((3, 4), 0.25))
    torch.testing.assert_close(unchanged, keypoints)


def test_policy_head_is_batched_over_samples_and_equals_one_sample_at_a_time():
    torch.manual_seed(0)
    net = IntentionPolicyNet(
        action_dim=3,
        intention_dim=5,
        pose_dim=2,
        trunk_channels=(4, 6),
        trunk_kernel_sizes=(3, 3),
        trunk_strides=(2, 1),
    )
    images = torch.rand(2, 4, 3, 16, 12)  # B=2, T=4 non-square frames
    pose = torch.randn(2, 4, 2)
    keypoints = net.encode(images)
    assert keypoints.shape == (2, 4, 6, 2)
    z = torch.randn(2, 7, 5)
    actions, attention = net.head(keypoints, z, pose)
    assert actions.shape == (2, 7, 4, 3) and attention.shape == (2, 7, 6)
    for n in range(7):
        single, _ = net.head(keypoints, z[:, n : n + 1], pose)
        torch.testing.assert_close(actions[:, n : n + 1], single)


def test_deterministic_network_has_no_intention_module_and_ignores_z():
    net = IntentionPolicyNet(
        action_dim=2,
        intention_dim=None,
        trunk_channels=(4,),
        trunk_kernel_sizes=(3,),
        trunk_strides=(1,),
    )
    assert net.attention is None and not net.stochastic
    keypoints = net.encode(torch.rand(3, 1, 3, 8, 8))
    out, attention = net.head(keypoints, None)
    assert out.shape == (3, 1, 1, 2) and attention is None


def test_priors_have_the_documented_support():
    g = torch.Generator().manual_seed(0)
    multinomial = IntentionPrior("multinomial", 5).sample((1000,), generator=g)
    assert multinomial.shape == (1000, 5)
    assert set(multinomial.unique().tolist()) == {0.0, 1.0, 2.0, 3.0, 4.0}
    normal = IntentionPrior("normal", 3).sample((4000,), generator=g)
    assert abs(normal.mean()) < 0.05 and abs(normal.std() - 1) < 0.05


def test_replicate_padding_keeps_a_featureless_image_from_pulling_keypoints_to_the_border():
    from lightning_modules.components.conv_trunk import ConvTrunk

    torch.manual_seed(0)
    blank = torch.full((1, 3, 16, 16), 0.5)
    keypoints = {}
    for mode in ("zeros", "replicate"):
        trunk = ConvTrunk(3, (8, 8), (5, 3), (2, 1), padding_mode=mode)
        with torch.no_grad():
            trunk.layers[0].bias.fill_(0.3)  # a non-zero response everywhere, as after training
            features = trunk(blank)
        assert features.shape == (1, 8, 8, 8)
        keypoints[mode] = SpatialSoftmax(temperature=0.05)(features)[0]
    # a constant image gives constant maps with replicate padding: every keypoint at the centre
    torch.testing.assert_close(keypoints["replicate"], torch.zeros(8, 2), atol=1e-5, rtol=0)
    # zero padding makes the border a "feature": keypoints move off the centre
    assert keypoints["zeros"].abs().max() > 0.2
