"""``intentlab sweep FILE --retest CHILD[,CHILD] [--KEY VALUE ...]``: test finished children again.

A metric added to a model after a sweep's children ran is not in their runs. A retest runs
``intentlab test`` on a child's ``best.ckpt`` (the state its own final test used,
:mod:`intentlab.model_checkpoint`) with the child's own configuration: the sweep's base files, the
variant's files and overrides, the seed. Further ``--KEY VALUE`` options after the children are
passed on, for evaluation settings (``--model.init_args.figure_clips 1``, say). Each retest is its
own MLflow run in the experiment ``<sweep name>-retest``, named after the child, tagged
``tested_from_run_id`` with the child's run by the CLI; ``intentlab report FILE --retests`` fills
the metrics a child's own test did not log from the newest such run and names it under the table.
Children are tested one after another, each process's output in ``logs/<sweep name>-retest/``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from intentlab.best_checkpoint import BEST_FILE, best_checkpoint
from intentlab.sweep import Child, Sweep, child_checkpoint_dir

RETEST_SUFFIX = "-retest"


def retest_children(
    children: list[Child], names: list[str], sweep: Sweep
) -> list[tuple[Child, Path]]:
    """The children named (``ours-seed0``, ...), each with its best checkpoint
    (:func:`intentlab.best_checkpoint.best_checkpoint`, as a variant started from another child
    reads it); raises ``ValueError`` naming a child the sweep does not have or one that has no
    checkpoint yet."""
    by_name = {c.name: c for c in children}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(
            f"--retest {','.join(unknown)}: no such child in {sweep.name} "
            f"(its children: {', '.join(by_name)})"
        )
    chosen, missing = [], []
    for child in (by_name[n] for n in names):
        folder = child_checkpoint_dir(sweep.name, child)
        try:
            chosen.append((child, best_checkpoint(folder)))
        except FileNotFoundError:
            missing.append(f"{child.name} ({folder / BEST_FILE})")
    if missing:
        raise ValueError(
            f"--retest: no {BEST_FILE} for {', '.join(missing)}; the child has not finished "
            f"here: run `intentlab sweep {sweep.path or sweep.name}` first"
        )
    return chosen


def retest_command(sweep: Sweep, child: Child, checkpoint: Path, options: list[str]) -> list[str]:
    """The ``intentlab test`` process for one child's ``checkpoint``, with ``options`` last."""
    return [
        sys.executable,
        "-m",
        "intentlab",
        "test",
        *child.cli_args(),
        "--ckpt_path",
        str(checkpoint),
        "--trainer.logger.init_args.experiment_name",
        sweep.name + RETEST_SUFFIX,
        "--trainer.logger.init_args.run_name",
        child.name,
        "--trainer.enable_progress_bar",
        "false",
        *options,
    ]


def check_options(options: list[str]) -> None:
    """Refuse passed-on options that are not ``--KEY VALUE`` pairs or that would move the retest's
    run or checkpoint elsewhere (the report finds retests by their tag, the checkpoint is the
    child's)."""
    keys = options[0::2]
    if len(options) % 2 or not all(k.startswith("--") for k in keys):
        raise ValueError(
            f"--retest: the options after it must be --KEY VALUE pairs, got {' '.join(options)}"
        )
    fixed = [k for k in keys if k in ("--ckpt_path", "--config")]
    if fixed:
        raise ValueError(
            f"--retest: {', '.join(fixed)} cannot be changed: a retest tests the child's own "
            "best.ckpt under the child's own configuration"
        )


def run_retests(
    sweep: Sweep, children: list[tuple[Child, Path]], options: list[str], threads: int
) -> int:
    """Test each (child, checkpoint) in turn; returns how many failed (each failure's log is
    named)."""
    from intentlab.sweep_runner import run_child_process

    log_dir = Path("logs") / (sweep.name + RETEST_SUFFIX)
    log_dir.mkdir(parents=True, exist_ok=True)
    env = {"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    failed = 0
    for i, (child, checkpoint) in enumerate(children, 1):
        log = log_dir / f"{child.name}.log"
        print(f"[{i}/{len(children)}] {child.name}: testing its best.ckpt (log: {log})", flush=True)
        started = time.time()
        code = run_child_process(retest_command(sweep, child, checkpoint, options), str(log), env)
        took = (time.time() - started) / 60
        if code:
            failed += 1
            print(f"  failed (exit {code}) after {took:.1f} min: see {log}", file=sys.stderr)
        else:
            print(f"  done in {took:.1f} min", flush=True)
    return failed
