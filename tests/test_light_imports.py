"""What only dispatches, reads or prepares the MLflow store starts without torch and Lightning,
whose import costs a process about 10 s: ``intentlab report``, the store's schema lock, the sweep
file and lock, and the runner module each of a sweep's child jobs unpickles before it starts its
``intentlab fit``."""

import subprocess
import sys

LIGHT = (
    "intentlab.commands",
    "intentlab.report",
    "intentlab.tracking_store",
    "intentlab.sweep",
    "intentlab.sweep_lock",
    "intentlab.sweep_runner",
)


def test_the_command_the_report_and_the_store_helpers_import_neither_torch_nor_lightning():
    code = (
        f"import sys; import {', '.join(LIGHT)}; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'lightning'}))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]"
