"""A callback for the DDP test: after training, compare the optimistic buffers of all ranks."""

import json

import lightning.pytorch as pl


class BufferProbe(pl.Callback):
    def __init__(self, output: str = "probe.json") -> None:
        self.output = output

    def on_train_end(self, trainer, pl_module) -> None:
        values = trainer.strategy.all_gather(pl_module.buffer.values)  # [world, K, M]
        sizes = trainer.strategy.all_gather(pl_module.buffer.size)
        if trainer.global_rank == 0:
            with open(self.output, "w") as f:
                json.dump(
                    {
                        "world_size": trainer.world_size,
                        "identical": bool((values == values[0]).all()),
                        "sizes": sizes.tolist(),
                        "steps": trainer.global_step,
                    },
                    f,
                )
