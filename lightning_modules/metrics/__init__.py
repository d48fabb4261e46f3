"""torchmetrics-style metrics, named the same across methods where they mean the same."""
