"""intentlab: learning multi-modal behaviour and stochastic dynamics with latent variables."""

__version__ = "0.1.0"
