"""Video metrics of Table 1 (best-of-K SSIM/PSNR, diversity, FVD) and the video figures."""

import logging
import math
import warnings

import numpy as np
import pytest
import torch

from lightning_modules.metrics import video as vm
from lightning_modules.plots import video as vp

# ------------------------------------------------------------------------------ Frechet distance


def test_frechet_diagonal_closed_form():
    f64 = dict(dtype=torch.float64)
    mu1, mu2 = torch.tensor([0.0, 1.0, -2.0], **f64), torch.tensor([1.0, 3.0, 0.5], **f64)
    s1, s2 = torch.tensor([1.0, 4.0, 0.25], **f64), torch.tensor([9.0, 1.0, 2.0], **f64)
    expected = float(((mu1 - mu2) ** 2).sum() + (s1 + s2 - 2 * (s1 * s2).sqrt()).sum())
    assert vm.frechet_distance(mu1, torch.diag(s1), mu2, torch.diag(s2)) == pytest.approx(
        expected, rel=1e-10
    )


def test_frechet_equal_full_covariances_leave_only_the_mean_term():
    a = torch.tensor([[2.0, 0.3, 0.1], [0.0, 1.0, -0.4], [0.5, 0.2, 1.5]])
    sigma = a @ a.T  # non-diagonal, positive definite
    mu1, mu2 = np.array([1.0, 2.0, 3.0]), np.array([0.0, 2.5, 1.0])
    assert vm.frechet_distance(mu1, sigma.numpy(), mu2, sigma.numpy()) == pytest.approx(
        1 + 0.25 + 4, abs=1e-9
    )
    assert vm.frechet_distance(mu1, sigma, mu1, sigma) == pytest.approx(0.0, abs=1e-9)


def test_frechet_commuting_non_diagonal_covariances():
    q, _ = torch.linalg.qr(
        torch.tensor([[1.0, 2.0, 0.0], [0.5, -1.0, 3.0], [2.0, 0.0, 1.0]], dtype=torch.float64)
    )
    a, b = (
        torch.tensor([1.0, 4.0, 9.0], dtype=torch.float64),
        torch.tensor([4.0, 1.0, 0.0], dtype=torch.float64),
    )
    s1, s2 = q @ torch.diag(a) @ q.T, q @ torch.diag(b) @ q.T  # singular S2 included
    expected = float((a + b - 2 * (a * b).sqrt()).sum())  # = 1 + 1 + 9
    assert expected == pytest.approx(11.0)
    # S2's zero eigenvalue comes out of float64 round-off as some delta ~ n eps ||S1|| ||S2||, and
    # 2 sqrt(delta) (up to 2e-7 here) lands in the trace: that, not 1e-8, is the attainable accuracy
    delta = 3 * np.finfo(np.float64).eps * float(a.max() * b.max())
    tolerance = 2 * 3 * np.sqrt(delta)  # one such square root per eigenvalue, with margin
    assert tolerance < 1e-5  # still a test of the formula (a wrong term is off by >= 1)
    assert vm.frechet_distance(torch.zeros(3), s1, torch.zeros(3), s2) == pytest.approx(
        expected, abs=tolerance
    )


def test_frechet_matches_scipy_sqrtm_on_random_covariances():
    linalg = pytest.importorskip("scipy.linalg")
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
    s1, s2 = a @ a.T, b @ b.T
    mu1, mu2 = rng.normal(size=6), rng.normal(size=6)
    root = np.real(linalg.sqrtm(s1 @ s2))
    expected = float(((mu1 - mu2) ** 2).sum() + np.trace(s1 + s2 - 2 * root))
    assert vm.frechet_distance(mu1, s1, mu2, s2) == pytest.approx(expected, rel=1e-8)


def test_frechet_from_samples_approaches_closed_form():
    gen = torch.Generator().manual_seed(0)
    l1 = torch.tensor([[1.0, 0.0], [0.8, 0.6]], dtype=torch.float64)
    l2 = torch.tensor([[2.0, 0.0], [-0.5, 0.5]], dtype=torch.float64)
    mu1, mu2 = (
        torch.tensor([0.0, 0.0], dtype=torch.float64),
        torch.tensor([1.0, -1.0], dtype=torch.float64),
    )
    n = 200_000
    f1 = mu1 + torch.randn(n, 2, generator=gen, dtype=torch.float64) @ l1.T
    f2 = mu2 + torch.randn(n, 2, generator=gen, dtype=torch.float64) @ l2.T
    exact = vm.frechet_distance(mu1, l1 @ l1.T, mu2, l2 @ l2.T)
    assert exact > 1.0
    assert vm.frechet_distance_from_features(f1, f2) == pytest.approx(exact, rel=0.02)


def test_gaussian_stats_needs_two_samples():
    with pytest.raises(ValueError):
        vm.gaussian_stats(torch.zeros(1, 3))


# ------------------------------------------------------------------------------ best of K


def _video(b, t, seed, size=16):
    return torch.rand(b, t, 3, size, size, generator=torch.Generator().manual_seed(seed))


def test_rollout_scores_shapes_and_perfect_rollout():
    target = _video(2, 3, 0)
    rollouts = torch.stack([target, torch.zeros_like(target), (target + 0.1).clamp(0, 1)], dim=1)
    ssim, psnr = vm.rollout_scores(rollouts, target)
    assert ssim.shape == psnr.shape == (2, 3, 3)
    assert torch.allclose(ssim[:, 0], torch.ones(2, 3), atol=1e-5)
    assert torch.all(psnr[:, 0] == 100.0)  # an identical frame's infinite PSNR, capped
    assert torch.all(ssim[:, 1] < 0.2) and torch.all(psnr[:, 1] < psnr[:, 2])
    _, raw = vm.rollout_scores(rollouts, target, max_psnr=None)
    assert torch.isinf(raw[:, 0]).all() and torch.isfinite(raw[:, 1:]).all()


def test_rollout_scores_chunking_is_transparent():
    target = _video(2, 2, 1)
    rollouts = (
        target.unsqueeze(1)
        + 0.05 * torch.randn(2, 4, 2, 3, 16, 16, generator=torch.Generator().manual_seed(2))
    ).clamp(0, 1)
    whole = vm.rollout_scores(rollouts, target)
    chunked = vm.rollout_scores(rollouts, target, chunk_size=3)
    assert torch.allclose(whole[0], chunked[0], atol=1e-6) and torch.allclose(
        whole[1], chunked[1], atol=1e-5
    )


def test_best_of_k_with_exact_and_black_rollouts():
    target = _video(1, 4, 3)
    black = torch.zeros_like(target)
    rollouts = torch.stack([black, target], dim=1)  # the exact rollout is not the first
    ssim, psnr = vm.rollout_scores(rollouts, target)
    out = vm.best_of_k_video_metrics(ssim, psnr)
    assert out["ssim_best"].item() == pytest.approx(1.0, abs=1e-5)
    assert out["psnr_best"].item() == pytest.approx(100.0)
    black_ssim = ssim[0, 0].mean().item()
    assert out["ssim_worst"].item() == pytest.approx(black_ssim, abs=1e-6)
    assert out["diversity_ssim"].item() == pytest.approx(1.0 - black_ssim, abs=1e-5)
    assert out["psnr_worst"].item() == pytest.approx(psnr[0, 0].mean().item(), rel=1e-6)
    assert out["num_sequences"].item() == 1


def test_best_is_chosen_per_sequence_not_per_frame():
    # rollout 0 wins frame 0, rollout 1 wins frame 1 and on average: the best curve is rollout 1's.
    ssim = torch.tensor([[[0.9, 0.1], [0.5, 0.8]]])
    out = vm.best_of_k_video_metrics(ssim, ssim * 10)
    assert out["ssim_best"].item() == pytest.approx((0.5 + 0.8) / 2)  # not (0.9 + 0.8) / 2
    assert out["ssim_worst"].item() == pytest.approx((0.9 + 0.1) / 2)


def test_select_by_own_vs_ssim():
    ssim = torch.tensor([[[0.9, 0.9], [0.5, 0.5]]])  # rollout 0 best by SSIM
    psnr = torch.tensor([[[20.0, 20.0], [30.0, 30.0]]])  # rollout 1 best by PSNR
    own = vm.best_of_k_video_metrics(ssim, psnr, select_by="own")
    by_ssim = vm.best_of_k_video_metrics(ssim, psnr, select_by="ssim")
    assert own["psnr_best"].item() == pytest.approx(30.0) and by_ssim[
        "psnr_best"
    ].item() == pytest.approx(20.0)
    assert own["ssim_best"].item() == by_ssim["ssim_best"].item() == pytest.approx(0.9)
    with pytest.raises(ValueError):
        vm.best_of_k_video_metrics(ssim, psnr, select_by="frame")


def test_median_over_sequences_per_frame_then_mean_over_time():
    # one rollout per sequence, so best == worst == the curve; 3 sequences, 2 frames
    curves = torch.tensor([[0.1, 0.2], [0.2, 0.9], [0.9, 0.4]])
    out = vm.best_of_k_video_metrics(curves.unsqueeze(1), 10 * curves.unsqueeze(1), per_frame=True)
    median_per_frame = torch.tensor([0.2, 0.4])
    assert torch.allclose(out["ssim_best_per_frame"], median_per_frame)
    assert out["ssim_best"].item() == pytest.approx(0.3)
    assert out["ssim_best"].item() != pytest.approx(curves.mean().item())  # the mean would be 0.45
    # median of time-means: 0.55
    assert out["ssim_best"].item() != pytest.approx(curves.mean(1).median().item())
    assert out["psnr_best"].item() == pytest.approx(3.0)
    # an even count averages the middle two, as np.nanquantile
    even = torch.tensor([[0.0], [0.2], [0.6], [1.0]])
    assert vm.best_of_k_video_metrics(even.unsqueeze(1), even.unsqueeze(1))[
        "ssim_best"
    ].item() == pytest.approx(0.4)


def test_diversity_is_the_mean_over_sequences():
    ssim = torch.tensor(
        [[[1.0, 1.0], [0.0, 0.0]], [[0.5, 0.5], [0.3, 0.3]], [[0.8, 0.8], [0.7, 0.7]]]
    )
    out = vm.best_of_k_video_metrics(ssim, ssim)
    assert out["diversity_ssim"].item() == pytest.approx((1.0 + 0.2 + 0.1) / 3)


def test_metric_accumulates_over_updates():
    target = _video(5, 3, 4)
    noise = torch.rand(5, 4, 1, 1, 1, 1, generator=torch.Generator().manual_seed(5)) * 0.5
    rollouts = (target.unsqueeze(1) * (1 - noise)).clamp(0, 1)
    once = vm.BestOfKVideoMetrics()
    once.update(rollouts, target)
    twice = vm.BestOfKVideoMetrics()
    twice.update(rollouts[:2], target[:2])
    twice.update(rollouts[2:], target[2:])
    a, b = once.compute(), twice.compute()
    assert a.keys() == b.keys()
    for key in a:
        assert torch.allclose(a[key], b[key], atol=1e-6), key
    assert a["num_sequences"].item() == 5
    # the median over the whole set differs from a mean of per-batch medians in general
    ssim, psnr = vm.rollout_scores(rollouts, target)
    assert torch.allclose(
        a["ssim_best"], vm.best_of_k_video_metrics(ssim, psnr)["ssim_best"], atol=1e-6
    )
    scores = vm.BestOfKVideoMetrics()
    scores.update(ssim=ssim, psnr=psnr)
    assert torch.allclose(scores.compute()["psnr_best"], a["psnr_best"])
    with pytest.raises(ValueError):
        scores.update(rollouts, target, ssim=ssim, psnr=psnr)


# ------------------------------------------------------------------------------ FVD


class _FakeI3D(torch.nn.Module):
    """Mimics the I3D port's call: ``forward(x [N, 3, T, 224, 224] in [-1, 1], rescale, resize,
    return_features) -> [N, D]``; checks the preprocessing inside the scripted module."""

    def forward(
        self,
        x: torch.Tensor,
        rescale: bool = False,
        resize: bool = False,
        return_features: bool = False,
    ) -> torch.Tensor:
        assert x.dim() == 5 and x.shape[1] == 3 and x.shape[3] == 224 and x.shape[4] == 224
        assert not rescale and return_features
        assert bool(x.min() >= -1.0) and bool(x.max() <= 1.0)
        mean = x.mean(dim=(2, 3, 4))
        std = x.std(dim=(2, 3, 4))
        first = x[:, :, 0].mean(dim=(2, 3))
        return torch.cat([mean, std, first, mean * mean], dim=1)


@pytest.fixture
def fake_i3d(tmp_path):
    path = tmp_path / "i3d_torchscript.pt"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # torch.jit.script's deprecation notice
        torch.jit.script(_FakeI3D()).save(str(path))
    return path


def _clips(n, seed, shift=0.0):
    g = torch.Generator().manual_seed(seed)
    level = torch.rand(n, 1, 3, 1, 1, generator=g) * 0.6 + 0.2
    clips = level + 0.1 * torch.rand(n, 4, 3, 8, 8, generator=g)
    return (clips + shift).clamp(0, 1)


def test_fvd_without_weights_returns_none_and_warns(caplog):
    videos = _clips(4, 0)
    with caplog.at_level(logging.WARNING, logger=vm.__name__):
        with pytest.warns(vm.FVDNotComputedWarning, match="--model.init_args.i3d_path"):
            assert vm.fvd_or_none(videos, videos, None) is None
        with pytest.warns(vm.FVDNotComputedWarning, match="NOT computed"):
            assert vm.fvd_metric_or_none(None) is None
    assert "FVD is NOT computed" in caplog.text and "i3d_torchscript.pt" in caplog.text


def test_fvd_with_missing_or_bad_path_raises_naming_it(tmp_path):
    missing = tmp_path / "nowhere" / "i3d.pt"
    with pytest.raises(FileNotFoundError, match="nowhere") as info:
        vm.fvd_metric_or_none(missing)
    assert "i3d_torchscript.pt" in str(info.value)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torchscript archive")
    with pytest.raises(RuntimeError, match="junk.pt") as info:
        vm.I3DFeatureExtractor(junk)
    assert "i3d_torchscript.pt" in str(info.value)


def test_fvd_with_fake_extractor(fake_i3d):
    real = _clips(12, 1)
    same = vm.fvd_metric_or_none(fake_i3d, populations=3, sample_size=4, batch_size=5)
    assert isinstance(same, vm.FrechetVideoDistance)
    same.update(real[:7], real[:7])
    same.update(real[7:], real[7:])
    assert same.compute().item() == pytest.approx(0.0, abs=1e-6)
    assert len(same.population_scores) == 3
    assert not any("extractor" in key or "net" in key for key in same.state_dict())
    shifted = vm.fvd_or_none(real, _clips(12, 1, shift=0.2), fake_i3d, populations=3, sample_size=4)
    other = vm.fvd_or_none(real, _clips(12, 2), fake_i3d, populations=3, sample_size=4)
    assert shifted > 0.05 and other > 0.0 and math.isfinite(shifted)


def test_fvd_populations_and_small_sample_fallback():
    g = torch.Generator().manual_seed(0)
    real = torch.randn(10, 2, generator=g, dtype=torch.float64)
    fake = real + 1.0
    scores = vm.population_fvds(real, fake, populations=5, sample_size=4)
    assert len(scores) == 2  # 10 // 4 populations of 4
    assert all(s == pytest.approx(2.0, abs=1e-9) for s in scores)  # a pure shift of (1, 1)
    with pytest.warns(UserWarning, match="not comparable"):
        single = vm.population_fvds(real, fake, populations=5, sample_size=256)
    assert single == [pytest.approx(2.0, abs=1e-9)]
    metric = vm.FrechetVideoDistance(
        lambda v: v.flatten(1)[:, :2].double(), populations=2, sample_size=3
    )
    metric.update(torch.rand(6, 1, 1, 1, 2, generator=g), torch.rand(6, 1, 1, 1, 2, generator=g))
    metric.compute()
    assert len(metric.population_scores) == 2


def test_i3d_preprocess_resizes_and_rescales(fake_i3d):
    extractor = vm.I3DFeatureExtractor(fake_i3d)
    x = extractor.preprocess(torch.ones(2, 5, 1, 8, 8))
    assert x.shape == (2, 3, 5, 224, 224) and torch.all(x == 1.0)
    assert torch.all(extractor.preprocess(torch.zeros(1, 2, 3, 8, 8)) == -1.0)


# ------------------------------------------------------------------------------ figures and GIFs


def test_slot_decomposition_strip_rows():
    t, k = 3, 4
    masks = torch.softmax(torch.randn(t, k, 1, 8, 8), dim=1)
    slots = torch.rand(t, k, 3, 8, 8)
    images = (masks * slots).sum(1)
    fig = vp.slot_decomposition_strip(images, images, masks, slots)
    assert len(fig.axes) == 2 + k
    assert [ax.get_ylabel() for ax in fig.axes[:3]] == ["observed", "reconstruction", "slot 0"]
    masks2 = torch.zeros(t, k, 1, 8, 8)
    masks2[:, 1], masks2[:, 3] = 0.7, 0.3
    fig2 = vp.slot_decomposition_strip(images, images, masks2, slots, max_slots=2)
    assert [ax.get_ylabel() for ax in fig2.axes] == [
        "observed",
        "reconstruction",
        "slot 1",
        "slot 3",
    ]
    width = fig.axes[0].images[0].get_array().shape[1]
    assert width == t * (8 + vp.PAD) + vp.PAD  # one column per time step
    import matplotlib.pyplot as plt

    plt.close(fig)
    plt.close(fig2)


def test_rollout_strip_rows_and_order():
    context, target = torch.rand(2, 3, 8, 8), torch.rand(3, 3, 8, 8)
    rollouts = torch.rand(7, 3, 3, 8, 8)
    fig = vp.rollout_strip(context, target, rollouts, max_rollouts=5)
    assert len(fig.axes) == 6 and fig.axes[0].get_ylabel() == "ground truth"
    scores = torch.tensor([0.1, 0.9, 0.3, 0.2, 0.5, 0.0, 0.4])
    fig2 = vp.rollout_strip(context, target, rollouts, max_rollouts=2, scores=scores)
    assert len(fig2.axes) == 3
    assert fig2.axes[1].get_ylabel().startswith("rollout 1") and fig2.axes[
        2
    ].get_ylabel().startswith("rollout 4")
    import matplotlib.pyplot as plt

    plt.close(fig)
    plt.close(fig2)


def test_write_gif_frames_and_upscaling(tmp_path):
    from PIL import Image

    frames = torch.stack([torch.full((3, 32, 32), v) for v in torch.linspace(0, 1, 6)])
    path = vp.write_gif(frames, tmp_path / "video.gif", fps=5)
    with Image.open(path) as gif:
        assert gif.n_frames == 6 and gif.size == (128, 128)
        assert gif.info.get("duration") == 200
        gif.seek(5)
        assert np.asarray(gif.convert("RGB"))[64, 64].tolist() == [255, 255, 255]


def test_rollout_gif_tiles_truth_and_rollouts(tmp_path):
    from PIL import Image

    context = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    target = torch.rand(3, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    rollouts = torch.rand(4, 3, 3, 32, 32, generator=torch.Generator().manual_seed(2))
    path = vp.rollout_gif(
        context, target, rollouts, tmp_path / "out" / "rollouts.gif", max_rollouts=3
    )
    with Image.open(path) as gif:
        assert gif.n_frames == 5
        # truth + 3 rollouts in one row, 2 px padding
        assert gif.size == (
            4 * 128 + 5 * 2,
            128 + 2 * 2,
        )
