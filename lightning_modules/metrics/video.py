"""Video prediction metrics of the object-centric world model paper's Table 1 (BAIR towel pick):
accuracy (best-of-K SSIM and PSNR), diversity (best minus worst SSIM) and realism (FVD).

Shapes: ``rollouts [B, K, H_t, C, H, W]`` (K sampled futures of each of B sequences, H_t future
frames), ``target [B, H_t, C, H, W]``, pixels in ``[0, 1]``. Scores are ``[B, K, H_t]``.

Accuracy and diversity follow the paper ("the median per-frame SSIM and PSNR of the best out of
K=100 future rollouts averaged over time steps", "the difference between best and worst SSIM out
of 100 rollouts") as implemented in the authors' evaluation code
(pemami4911/symmetric-and-object-centric-world-models, ``lib/metrics.py`` and ``eval_model.py``):

* best / worst rollout: chosen **per sequence, not per frame**, as the rollout with the highest /
  lowest score summed (equivalently: averaged) over the frames. Each metric picks its own rollout
  there (the best-PSNR rollout by PSNR, the best-SSIM one by SSIM): ``select_by="own"``, the
  default; ``select_by="ssim"`` picks both by SSIM. The authors sum over the whole evaluated
  sequence, context reconstructions included; here only the future frames are given and used.
* ``ssim_best`` / ``psnr_best`` (and ``*_worst``): for every future time step the median over the
  sequences of the best rollout's score (``nanquantile(..., 0.5)`` over sequences, the middle two
  averaged for an even count, as ``np.nanquantile`` there), then the mean over the time steps.
* ``diversity_ssim``: per sequence, the best rollout's time-averaged SSIM minus the worst's, then
  the mean over sequences (the authors' README: "the difference in the average SSIM over the 100
  rollouts per video"). ``ssim_best - ssim_worst`` (the same difference through the per-frame
  medians) can be formed from the returned values.

SSIM is torchmetrics' Gaussian SSIM (sigma 1.5, 11x11 window, per-channel then averaged), as the
authors' ``skimage.metrics.structural_similarity(..., multichannel=True, gaussian_weights=True)``
except that skimage also rescales the variances by N/(N-1) (``use_sample_covariance``) and, in the
skimage 0.16 the authors pinned, takes ``data_range`` = 2 for float images (the float dtype range
[-1, 1]); pass ``ssim_data_range=2.0`` to reproduce that constant. PSNR uses ``data_range`` (1 for
``[0, 1]`` frames, as skimage infers for non-negative float images).

A frame identical to its target has infinite PSNR (torchmetrics and skimage both return ``inf``).
``rollout_scores`` caps PSNR at ``max_psnr`` (default 100 dB, i.e. an MSE of 1e-10 at data range 1)
so that averages stay finite; ``max_psnr=None`` keeps ``inf``.

FVD (realism) is the Frechet distance between Gaussians fitted to I3D features of real and
generated videos, see ``FrechetVideoDistance``.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torchmetrics import Metric
from torchmetrics.functional.image import (
    peak_signal_noise_ratio,
    structural_similarity_index_measure,
)
from torchmetrics.utilities import dim_zero_cat

log = logging.getLogger(__name__)

SELECT_BY = ("own", "ssim")
TIERS = ("ssim_best", "ssim_worst", "psnr_best", "psnr_worst")


# --------------------------------------------------------------------------------------------
# Accuracy and diversity
# --------------------------------------------------------------------------------------------


def rollout_scores(
    rollouts: torch.Tensor,
    target: torch.Tensor,
    data_range: float = 1.0,
    *,
    ssim_data_range: float | None = None,
    max_psnr: float | None = 100.0,
    chunk_size: int = 2048,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-frame SSIM and PSNR ``[B, K, H_t]`` of every rollout frame against the target frame.

    ``rollouts [B, K, H_t, C, H, W]``, ``target [B, H_t, C, H, W]``. The ``B*K*H_t`` frame pairs
    are scored in batches of ``chunk_size`` images (one torchmetrics call each, ``reduction="none"``
    for SSIM, ``dim=(1, 2, 3)`` with ``reduction="none"`` for PSNR: one value per image).
    ``ssim_data_range`` (default: ``data_range``) sets SSIM's constants; ``max_psnr`` caps PSNR.
    """
    if rollouts.ndim != 6 or target.ndim != 5:
        raise ValueError(
            f"expected rollouts [B, K, H_t, C, H, W] and target [B, H_t, C, H, W], got "
            f"{tuple(rollouts.shape)} and {tuple(target.shape)}"
        )
    b, k, t = rollouts.shape[:3]
    if target.shape[0] != b or target.shape[1:] != rollouts.shape[2:]:
        raise ValueError(
            f"target {tuple(target.shape)} does not match rollouts {tuple(rollouts.shape)}"
        )
    preds = rollouts.reshape(b * k * t, *rollouts.shape[3:]).float()
    truth = target.unsqueeze(1).expand_as(rollouts).reshape_as(preds).float()
    ssim_range = data_range if ssim_data_range is None else ssim_data_range
    ssim, psnr = [], []
    for start in range(0, preds.shape[0], chunk_size):
        p, q = preds[start : start + chunk_size], truth[start : start + chunk_size]
        ssim.append(
            structural_similarity_index_measure(p, q, data_range=ssim_range, reduction="none")
        )
        psnr.append(
            peak_signal_noise_ratio(p, q, data_range=data_range, reduction="none", dim=(1, 2, 3))
        )
    ssim = torch.cat(ssim).reshape(b, k, t)
    psnr = torch.cat(psnr).reshape(b, k, t)
    if max_psnr is not None:
        psnr = psnr.clamp(max=max_psnr)
    return ssim, psnr


def select_rollouts(
    ssim: torch.Tensor, psnr: torch.Tensor, select_by: str = "own"
) -> dict[str, torch.Tensor]:
    """Per-sequence curves ``[B, H_t]`` of the best and worst rollout (``ssim_best``, ``ssim_worst``,
    ``psnr_best``, ``psnr_worst``), chosen per sequence by the time-averaged score (see the module
    docstring), and ``diversity_ssim [B]``: best minus worst time-averaged SSIM."""
    if select_by not in SELECT_BY:
        raise ValueError(f"select_by must be one of {SELECT_BY}, got {select_by!r}")
    if ssim.shape != psnr.shape or ssim.ndim != 3:
        raise ValueError(
            f"expected ssim and psnr [B, K, H_t], got {tuple(ssim.shape)} and {tuple(psnr.shape)}"
        )
    ssim_avg, psnr_avg = ssim.mean(-1), psnr.mean(-1)  # [B, K]
    best_s, worst_s = ssim_avg.argmax(1), ssim_avg.argmin(1)
    if select_by == "own":
        best_p, worst_p = psnr_avg.argmax(1), psnr_avg.argmin(1)
    else:
        best_p, worst_p = best_s, worst_s
    rows = torch.arange(ssim.shape[0], device=ssim.device)
    curves = {
        "ssim_best": ssim[rows, best_s],
        "ssim_worst": ssim[rows, worst_s],
        "psnr_best": psnr[rows, best_p],
        "psnr_worst": psnr[rows, worst_p],
    }
    curves["diversity_ssim"] = curves["ssim_best"].mean(-1) - curves["ssim_worst"].mean(-1)
    return curves


def aggregate_curves(
    curves: dict[str, torch.Tensor], per_frame: bool = False
) -> dict[str, torch.Tensor]:
    """Table values from the per-sequence curves of ``select_rollouts`` (concatenated over the
    whole test set): per-frame median over sequences averaged over time for the tiers, the mean
    over sequences for ``diversity_ssim``. ``per_frame`` adds the ``[H_t]`` median curves
    (``ssim_best_per_frame``, ...)."""
    out: dict[str, torch.Tensor] = {}
    for name in TIERS:
        median = torch.nanquantile(curves[name].double(), 0.5, dim=0)  # [H_t]
        out[name] = median.mean().float()
        if per_frame:
            out[f"{name}_per_frame"] = median.float()
    out["diversity_ssim"] = curves["diversity_ssim"].double().nanmean().float()
    out["num_sequences"] = torch.tensor(float(curves["diversity_ssim"].shape[0]))
    return out


def best_of_k_video_metrics(
    ssim: torch.Tensor, psnr: torch.Tensor, select_by: str = "own", per_frame: bool = False
) -> dict[str, torch.Tensor]:
    """Accuracy and diversity of Table 1 from the scores ``[B, K, H_t]`` of all test sequences.

    Returns ``ssim_best``, ``psnr_best`` (accuracy), ``ssim_worst``, ``psnr_worst``,
    ``diversity_ssim`` and ``num_sequences``; definitions in the module docstring.
    """
    return aggregate_curves(select_rollouts(ssim, psnr, select_by), per_frame=per_frame)


class BestOfKVideoMetrics(Metric):
    """``best_of_k_video_metrics`` accumulated over batches (and processes): each ``update`` keeps
    only the per-sequence best/worst curves, ``compute`` takes the medians over every sequence
    seen, not per batch.

    ``update(rollouts, target)`` scores the frames with ``rollout_scores``;
    ``update(ssim=..., psnr=...)`` takes scores ``[B, K, H_t]`` computed elsewhere.
    """

    full_state_update = False
    higher_is_better = True

    def __init__(
        self,
        data_range: float = 1.0,
        ssim_data_range: float | None = None,
        max_psnr: float | None = 100.0,
        select_by: str = "own",
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        if select_by not in SELECT_BY:
            raise ValueError(f"select_by must be one of {SELECT_BY}, got {select_by!r}")
        self.data_range, self.ssim_data_range, self.max_psnr, self.select_by = (
            data_range,
            ssim_data_range,
            max_psnr,
            select_by,
        )
        for name in (*TIERS, "diversity_ssim"):
            self.add_state(name, default=[], dist_reduce_fx="cat")

    def update(
        self,
        rollouts: torch.Tensor | None = None,
        target: torch.Tensor | None = None,
        *,
        ssim: torch.Tensor | None = None,
        psnr: torch.Tensor | None = None,
    ) -> None:
        frames_given, scores_given = (
            rollouts is not None and target is not None,
            ssim is not None and psnr is not None,
        )
        if (
            frames_given == scores_given
            or (rollouts is None) != (target is None)
            or (ssim is None) != (psnr is None)
        ):
            raise ValueError("pass either rollouts and target, or ssim and psnr scores")
        if rollouts is not None:
            ssim, psnr = rollout_scores(
                rollouts,
                target,
                self.data_range,
                ssim_data_range=self.ssim_data_range,
                max_psnr=self.max_psnr,
            )
        for name, value in select_rollouts(ssim.float(), psnr.float(), self.select_by).items():
            getattr(self, name).append(value.detach())

    def compute(self) -> dict[str, torch.Tensor]:
        curves = {name: dim_zero_cat(getattr(self, name)) for name in (*TIERS, "diversity_ssim")}
        return aggregate_curves(curves)


# --------------------------------------------------------------------------------------------
# Frechet distance
# --------------------------------------------------------------------------------------------


def _as_float64(x) -> torch.Tensor:
    return (
        torch.as_tensor(np.asarray(x) if not torch.is_tensor(x) else x)
        .detach()
        .cpu()
        .to(torch.float64)
    )


def _psd_sqrt(matrix: torch.Tensor) -> torch.Tensor:
    """Square root of a symmetric positive semi-definite matrix (negative round-off eigenvalues
    clamped to 0)."""
    values, vectors = torch.linalg.eigh((matrix + matrix.T) / 2)
    return (vectors * values.clamp(min=0).sqrt()) @ vectors.T


def frechet_distance(mu1, sigma1, mu2, sigma2) -> float:
    """Frechet (2-Wasserstein) distance between N(mu1, sigma1) and N(mu2, sigma2):
    ``||mu1 - mu2||^2 + Tr(S1 + S2 - 2 (S1 S2)^(1/2))``, in float64.

    ``Tr((S1 S2)^(1/2))`` is computed as the sum of the square roots of the eigenvalues of
    ``S1^(1/2) S2 S1^(1/2)`` (similar to ``S1 S2``, symmetric and PSD), so it needs neither scipy's
    ``sqrtm`` nor its complex round-off handling. Accepts numpy arrays or tensors.
    """
    mu1, mu2, s1, s2 = (_as_float64(x) for x in (mu1, mu2, sigma1, sigma2))
    if mu1.shape != mu2.shape or s1.shape != s2.shape or s1.shape != (mu1.numel(), mu1.numel()):
        raise ValueError(
            f"shapes do not match: mu {tuple(mu1.shape)}, {tuple(mu2.shape)}; "
            f"sigma {tuple(s1.shape)}, {tuple(s2.shape)}"
        )
    root1 = _psd_sqrt(s1)
    middle = root1 @ s2 @ root1
    trace_sqrt = torch.linalg.eigvalsh((middle + middle.T) / 2).clamp(min=0).sqrt().sum()
    diff = mu1 - mu2
    return float(diff @ diff + torch.trace(s1) + torch.trace(s2) - 2 * trace_sqrt)


def gaussian_stats(features) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean ``[D]`` and unbiased (1/(N-1), as TF-GAN's ``frechet_classifier_distance`` in the
    reference FVD code) covariance ``[D, D]`` of ``features [N, D]``, in float64."""
    f = _as_float64(features)
    if f.ndim != 2 or f.shape[0] < 2:
        raise ValueError(f"need features [N >= 2, D], got {tuple(f.shape)}")
    return f.mean(0), torch.cov(f.T, correction=1).reshape(f.shape[1], f.shape[1])


def frechet_distance_from_features(features1, features2) -> float:
    """``frechet_distance`` between Gaussians fitted to ``features1 [N1, D]`` and ``features2 [N2, D]``."""
    return frechet_distance(*gaussian_stats(features1), *gaussian_stats(features2))


# --------------------------------------------------------------------------------------------
# FVD
# --------------------------------------------------------------------------------------------

I3D_FILE = "i3d_torchscript.pt"
I3D_FLAG = "--model.init_args.i3d_path"
#: Keyword arguments of the TorchScript I3D port's ``forward``: input already in [-1, 1] (no
#: [0, 255] -> [-1, 1] rescale), resized to 224x224 by the network (a no-op here: the frames are
#: resized before), 400-d pre-softmax logits returned as the features.
I3D_CALL_KWARGS = {"rescale": False, "resize": True, "return_features": True}
FVD_RESOLUTION = 224
I3D_DESCRIPTION = (
    f"the TorchScript port of the Kinetics-400 I3D of the reference FVD implementation "
    f"('{I3D_FILE}', the detector of StyleGAN-V's FVD)"
)


class FVDNotComputedWarning(UserWarning):
    """FVD was skipped because no I3D weights were given."""


def warn_fvd_not_computed(context: str = "") -> None:
    """The loud warning for a run without I3D weights: FVD is not computed (never from random
    weights)."""
    message = (
        f"FVD is NOT computed{f' ({context})' if context else ''}: no I3D weights were given. "
        f"Supply {I3D_DESCRIPTION} with {I3D_FLAG} /path/to/{I3D_FILE}"
    )
    warnings.warn(message, FVDNotComputedWarning, stacklevel=2)
    log.warning(message)


class I3DFeatureExtractor:
    """I3D features ``[N, 400]`` of videos ``[N, T, C, H, W]`` in ``[0, 1]``, from a user-supplied
    TorchScript file (``torch.jit.load``): the Kinetics-400 I3D port used by StyleGAN-V's FVD,
    matched there against the TF-Hub module of the reference FVD code.

    The port is called as ``net(x, rescale=False, resize=True, return_features=True)`` with
    ``x [N, 3, T, 224, 224]`` float in ``[-1, 1]`` (StyleGAN-V itself passes uint8 ``[0, 255]``
    with ``rescale=True``; the two are the same input). Preprocessing, as in the reference FVD
    code: frames resized bilinearly to 224x224 (``resolution``), ``2 x - 1``, grey frames repeated
    to 3 channels. The reference resizes with TF1's ``resize_bilinear`` (no half-pixel centres),
    so features can differ from it by interpolation round-off. Clips shorter than about 9 frames
    are too short for I3D's temporal strides (others pad them); BAIR clips here have 10 or more.

    Not an ``nn.Module``: holding it in a LightningModule keeps the I3D weights out of checkpoints.
    """

    def __init__(
        self,
        path: str | Path,
        batch_size: int = 16,
        resolution: int = FVD_RESOLUTION,
        call_kwargs: dict | None = None,
    ) -> None:
        self.path = Path(path).expanduser()
        if not self.path.is_file():
            raise FileNotFoundError(
                f"I3D weights for FVD not found at '{self.path}': expected {I3D_DESCRIPTION} "
                f"(pass it with {I3D_FLAG} /path/to/{I3D_FILE})"
            )
        try:
            with warnings.catch_warnings():
                # torch.jit.load's deprecation notice
                warnings.simplefilter("ignore", FutureWarning)
                self.net = torch.jit.load(str(self.path), map_location="cpu").eval()
        except Exception as error:  # any unreadable or non-TorchScript file
            raise RuntimeError(
                f"could not load I3D weights for FVD from '{self.path}' with torch.jit.load: expected "
                f"{I3D_DESCRIPTION}, not a state dict or checkpoint ({type(error).__name__}: {error})"
            ) from error
        self.batch_size, self.resolution = batch_size, resolution
        self.call_kwargs = dict(I3D_CALL_KWARGS if call_kwargs is None else call_kwargs)
        self._device = torch.device("cpu")

    def preprocess(self, videos: torch.Tensor) -> torch.Tensor:
        """``[N, T, C, H, W]`` in ``[0, 1]`` -> ``[N, 3, T, resolution, resolution]`` in ``[-1, 1]``."""
        if videos.ndim != 5 or videos.shape[2] not in (1, 3):
            raise ValueError(
                f"expected videos [N, T, C in (1, 3), H, W], got {tuple(videos.shape)}"
            )
        n, t, c, h, w = videos.shape
        frames = videos.reshape(n * t, c, h, w).float()
        if (h, w) != (self.resolution, self.resolution):
            size = (self.resolution, self.resolution)
            frames = F.interpolate(frames, size=size, mode="bilinear", align_corners=False)
        frames = frames.clamp(0, 1) * 2 - 1
        if c == 1:
            frames = frames.expand(-1, 3, -1, -1)
        return (
            frames.reshape(n, t, 3, self.resolution, self.resolution)
            .permute(0, 2, 1, 3, 4)
            .contiguous()
        )

    @torch.no_grad()
    def __call__(self, videos: torch.Tensor) -> torch.Tensor:
        if videos.device != self._device:
            self.net = self.net.to(videos.device)
            self._device = videos.device
        features = []
        for start in range(0, videos.shape[0], self.batch_size):
            x = self.preprocess(videos[start : start + self.batch_size])
            out = self.net(x, **self.call_kwargs)
            features.append(out.reshape(out.shape[0], -1).double().cpu())
        return torch.cat(features) if features else torch.zeros(0, 0, dtype=torch.float64)


def population_fvds(
    real_features, fake_features, populations: int = 5, sample_size: int = 256
) -> list[float]:
    """FVD of each population: the paper averages over five populations of 256 videos.

    The i-th population pairs real features ``[i*s, (i+1)*s)`` with fake ones of the same range
    (``s = sample_size``), as many as the smaller set fills, at most ``populations``. With fewer
    than ``sample_size`` videos of either kind there is a single population of all of them, and a
    warning: FVD grows as the sample size shrinks, so that value is not comparable with Table 1.
    """
    real, fake = _as_float64(real_features), _as_float64(fake_features)
    n = min(real.shape[0], fake.shape[0])
    count = min(populations, n // sample_size)
    if count == 0:
        message = (
            f"FVD from one population of {real.shape[0]} real and {fake.shape[0]} generated videos, "
            f"fewer than the sample size {sample_size}: not comparable with FVDs at {sample_size}"
        )
        warnings.warn(message, stacklevel=2)
        log.warning(message)
        return [frechet_distance_from_features(real, fake)]
    if count < populations:
        log.warning(
            "FVD averaged over %d population(s) of %d, not %d (only %d videos)",
            count,
            sample_size,
            populations,
            n,
        )
    spans = [slice(i * sample_size, (i + 1) * sample_size) for i in range(count)]
    return [frechet_distance_from_features(real[span], fake[span]) for span in spans]


class FrechetVideoDistance(Metric):
    """FVD of generated against real videos, averaged over populations (``population_fvds``).

    ``update(real_videos, fake_videos)``: ``[N, T, C, H, W]`` in ``[0, 1]`` each (for the paper's
    realism: the full clips, context frames included, one rollout per sequence); only the I3D
    features are kept. ``compute()`` returns the mean FVD; ``population_scores`` holds the FVD of
    each population of the last ``compute``. ``extractor`` is an ``I3DFeatureExtractor`` or any
    callable from videos to features ``[N, D]``; see ``fvd_metric_or_none`` for the optional case.
    """

    full_state_update = False
    higher_is_better = False

    def __init__(
        self,
        extractor: I3DFeatureExtractor | Callable[[torch.Tensor], torch.Tensor],
        populations: int = 5,
        sample_size: int = 256,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        if extractor is None:
            raise ValueError(
                "FrechetVideoDistance needs a feature extractor; fvd_metric_or_none makes FVD optional"
            )
        self.__dict__["extractor"] = (
            extractor  # never a registered submodule: no weights in state dicts
        )
        self.populations, self.sample_size = populations, sample_size
        self.population_scores: list[float] = []
        self.add_state("real_features", default=[], dist_reduce_fx="cat")
        self.add_state("fake_features", default=[], dist_reduce_fx="cat")

    def update(self, real_videos: torch.Tensor, fake_videos: torch.Tensor) -> None:
        self.real_features.append(
            torch.as_tensor(self.extractor(real_videos)).to(self.device, torch.float64)
        )
        self.fake_features.append(
            torch.as_tensor(self.extractor(fake_videos)).to(self.device, torch.float64)
        )

    def compute(self) -> torch.Tensor:
        real, fake = dim_zero_cat(self.real_features), dim_zero_cat(self.fake_features)
        self.population_scores = population_fvds(real, fake, self.populations, self.sample_size)
        return torch.tensor(float(np.mean(self.population_scores)), dtype=torch.float32)


def fvd_metric_or_none(
    i3d_path: str | Path | None,
    populations: int = 5,
    sample_size: int = 256,
    batch_size: int = 16,
    **metric_kwargs,
) -> FrechetVideoDistance | None:
    """A ``FrechetVideoDistance`` on the I3D at ``i3d_path``, or ``None`` with a loud
    ``FVDNotComputedWarning`` (and a logged warning) when no path is given. A path that is missing
    or not loadable raises, naming the path and the expected file."""
    if i3d_path is None or str(i3d_path) == "":
        warn_fvd_not_computed()
        return None
    extractor = I3DFeatureExtractor(i3d_path, batch_size=batch_size)
    return FrechetVideoDistance(
        extractor, populations=populations, sample_size=sample_size, **metric_kwargs
    )


def fvd_or_none(
    real_videos: torch.Tensor,
    fake_videos: torch.Tensor,
    i3d_path: str | Path | None,
    populations: int = 5,
    sample_size: int = 256,
    batch_size: int = 16,
) -> float | None:
    """One-shot FVD of ``fake_videos`` against ``real_videos`` (``[N, T, C, H, W]`` in ``[0, 1]``),
    or ``None`` (with the warning of ``fvd_metric_or_none``) without I3D weights."""
    metric = fvd_metric_or_none(i3d_path, populations, sample_size, batch_size)
    if metric is None:
        return None
    metric.update(real_videos, fake_videos)
    return float(metric.compute())
