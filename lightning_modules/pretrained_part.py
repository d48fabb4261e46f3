"""A part of a model copied from another run's file at the start of a fit, once.

Two options use it: ``IntentionPolicy``'s ``init_trunk_from`` (the conv trunk and keypoints of a
trained network) and ``ObjectCentricSSM``'s ``discovery_from`` (the decoder, refinement network and
lambda_0 of a discovery trained alone). The CLI loads the part before any data is generated, so a
missing or mismatched file fails first; the model's ``setup("fit")`` loads it when the model is fit
without the CLI. A fit that resumes from a checkpoint (``--ckpt_path``) does not read the file at
all: the checkpoint holds those weights as trained since, and Lightning restores them after
``setup``; a file moved or deleted since the first start does not block the resume.
"""

from __future__ import annotations

from lightning.pytorch.utilities import rank_zero_info


class PretrainedPart:
    """Mixin for a LightningModule with one hyper-parameter naming a file to copy a part from.

    Subclasses set ``pretrained_option`` (the hyper-parameter's name) and define
    ``load_part(path)``, which copies (and checks) the part.
    """

    pretrained_option: str

    def load_pretrained(self, resuming: bool = False) -> None:
        """Load the part named by ``pretrained_option`` once per fit.

        Args:
            resuming: the fit resumes from a checkpoint: the file is not read (the checkpoint's
                weights replace the part anyway) and a later call in ``setup`` does nothing.
        """
        path = self.hparams.get(self.pretrained_option)
        if not path or getattr(self, "_pretrained_loaded_from", None) == path:
            return
        if resuming:
            rank_zero_info(
                f"model.init_args.{self.pretrained_option}={path}: not read, the fit resumes "
                "from its checkpoint, which holds these weights as trained since"
            )
        else:
            self.load_part(path)
        self._pretrained_loaded_from = path

    def load_part(self, path: str) -> None:
        """Copy the part saved at ``path`` into this model (raises on a file that does not fit)."""
        raise NotImplementedError
