"""Run a sweep's children through submitit, with MLflow as the record of what is done.

One code path for every executor: ``local`` (submitit's LocalExecutor: each child a local
process), ``slurm`` (submitit's SlurmExecutor: each child a SLURM job) and ``debug`` (in this
process, for debugging). At most ``workers`` children are in flight at once.

State lives in MLflow, so the runner is crash-safe and idempotent:

* the parent run is keyed by a hash of the sweep file: running the same file again reuses it;
* a child whose ``config_hash`` already has a FINISHED run under that parent is skipped;
* a child that a sweep named under ``reuse:`` has finished is adopted from it, not trained
  (:mod:`intentlab.sweep_reuse`);
* a child left RUNNING by a runner that died is marked KILLED at the next start, and is then
  rerun -- resuming from its ``last.ckpt`` (or a newer ``resume.ckpt``,
  :mod:`intentlab.resume_point`) into the same MLflow run when it got that far; a
  ``last.ckpt`` of a child of another parent run (an earlier version of the sweep file) is set
  aside as ``<dir>.superseded-<time>`` and the child starts afresh;
* a child that exits non-zero is marked FAILED with the tail of its log as tag ``error``
  (a run is created for it if it died before opening one); the others go on;
* Ctrl-C cancels the children in flight and marks their runs KILLED before the runner exits.

* one runner per sweep at a time: a second one is refused, naming the first
  (:mod:`intentlab.sweep_lock`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from intentlab.best_checkpoint import best_checkpoint
from intentlab.resume_point import newest_resume_point
from intentlab.sweep import (
    HASH_TAG,
    PARENT_TAG,
    SEED_TAG,
    SWEEP_HASH_TAG,
    SWEEP_TAG,
    VARIANT_TAG,
    WALL_TAG,
    Child,
    Sweep,
    child_checkpoint_dir,
    content_hash,
)
from intentlab.sweep_status import STATUS_EVERY_S, RunningChild, Throttle, status_line
from intentlab.tracking_store import is_retest

ERROR_TAG = "error"
LOG_TAIL_LINES = 40


def default_workers(cpus: int | None = None) -> int:
    """Two torch threads per child when there are cores to spare, else one child."""
    cpus = cpus or os.cpu_count() or 1
    return max(1, cpus // 2)


def threads_per_child(workers: int, cpus: int | None = None) -> int:
    return max(1, (cpus or os.cpu_count() or 1) // workers)


def run_child_process(command: list[str], log_path: str, env_updates: dict[str, str]) -> int:
    """The job every executor runs: one ``intentlab fit`` process, its output appended to a log."""
    with open(log_path, "a") as log:
        log.write(f"$ {' '.join(command)}\n")
        log.flush()
        proc = subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **env_updates}
        )
        try:
            return proc.wait()
        except BaseException:  # cancelled: stop the child too
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
            raise


def make_executor(kind: str, folder: Path, timeout_min: int, slurm: dict[str, Any] | None = None):
    """A submitit executor; ``timeout_min`` bounds each child (submitit's local default is 2 min).

    ``slurm`` holds SlurmExecutor parameters without their prefix (``partition``, ``gpus_per_node``, ...).
    """
    import submitit

    if kind not in ("local", "slurm", "debug"):
        raise ValueError(f"--executor must be 'local', 'slurm' or 'debug', got {kind!r}")
    executor = submitit.AutoExecutor(folder=folder, cluster=kind)
    executor.update_parameters(
        timeout_min=timeout_min, **{f"slurm_{k}": v for k, v in (slurm or {}).items()}
    )
    return executor


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])[-5000:]
    except OSError:
        return ""


@dataclass
class Counts:
    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    running: int = 0

    @property
    def left(self) -> int:
        return self.total - self.skipped - self.done - self.failed - self.running


def selected_children(children: list[Child], variants: list[str]) -> set[str]:
    """Names of the children of ``variants`` and of every child whose checkpoint they start from.

    Raises:
        ValueError: naming a variant the sweep does not have.
    """
    known = {c.variant for c in children}
    unknown = [v for v in variants if v not in known]
    if unknown:
        raise ValueError(
            f"--only: no variant {', '.join(unknown)} in this sweep; it has {', '.join(sorted(known))}"
        )
    by_name = {c.name: c for c in children}
    selected: set[str] = set()
    stack = [c.name for c in children if c.variant in variants]
    while stack:
        name = stack.pop()
        if name not in selected:
            selected.add(name)
            stack.extend(by_name[name].needs.values())
    return selected


class SweepRunner:
    def __init__(
        self,
        sweep: Sweep,
        children: list[Child],
        workers: int | None = None,
        executor: str = "local",
        log_dir: Path | None = None,
        slurm: dict[str, Any] | None = None,
        timeout_min: int = 24 * 60,
        poll_s: float = 0.5,
        only: list[str] | None = None,
    ) -> None:
        from intentlab.tracking_store import active_tracking_uri

        self.sweep = sweep
        self.children = children
        self.children_by_name = {c.name: c for c in children}
        self.sweep_hash = content_hash(sweep.name, children)
        self.workers = workers or default_workers()
        self.threads = threads_per_child(self.workers)
        self.executor_kind = executor
        self.slurm = slurm
        self.timeout_min = timeout_min
        self.log_dir = Path(log_dir or Path("logs") / sweep.name)
        self.poll_s = poll_s
        self.only = selected_children(children, only) if only else None
        self.tracking_uri = active_tracking_uri()
        self._client = None
        self.parent_id: str | None = None
        self._experiment_id: str | None = None

    @property
    def client(self):
        """The MLflow client, created on first use (after the sweep's lock is held)."""
        if self._client is None:
            from mlflow import MlflowClient

            from intentlab.store_retry import RetryingClient
            from intentlab.tracking_store import ensure_store

            ensure_store(self.tracking_uri)
            # children write to the same store: wait out their locks, and hold a Ctrl-C until
            # the write under way is done (it would leave the store locked)
            self._client = RetryingClient(MlflowClient(self.tracking_uri), self.tracking_uri)
        return self._client

    # ---- MLflow bookkeeping ------------------------------------------------------------------
    def experiment_id(self) -> str:
        """The sweep's experiment, looked up (or created) once."""
        from intentlab.tracking_store import experiment_id

        if self._experiment_id is None:
            self._experiment_id = experiment_id(self.client, self.sweep.name, self.tracking_uri)
        return self._experiment_id

    def open_parent(self) -> str:
        """The parent run of this sweep file (same content hash), created on first use."""
        from intentlab.tracking import git_state

        exp_id = self.experiment_id()
        found = self.client.search_runs(
            [exp_id],
            f"tags.{PARENT_TAG} = '{self.sweep.name}' and tags.{SWEEP_HASH_TAG} = '{self.sweep_hash}'",
            order_by=["start_time DESC"],
            max_results=1,
        )
        if found:
            parent = found[0].info.run_id
            self.client.update_run(parent, status="RUNNING")
        else:
            run = self.client.create_run(
                exp_id,
                run_name=f"{self.sweep.name} (sweep)",
                tags={
                    PARENT_TAG: self.sweep.name,
                    SWEEP_TAG: self.sweep.name,
                    SWEEP_HASH_TAG: self.sweep_hash,
                    **git_state(),
                },
            )
            parent = run.info.run_id
            if self.sweep.path is not None:
                self.client.log_artifact(parent, str(self.sweep.path))
        self.parent_id = parent
        return parent

    def child_runs(self, status: str | None = None, child: Child | None = None) -> list:
        query = f"tags.`mlflow.parentRunId` = '{self.parent_id}'"
        if child is not None:
            query += f" and tags.{HASH_TAG} = '{child.config_hash}'"
        if status is not None:
            query += f" and attributes.status = '{status}'"
        runs = self.client.search_runs([self.experiment_id()], query, max_results=10000)
        return [run for run in runs if not is_retest(run)]  # neither finishes nor is killed

    def mark_running_children(self, status: str = "KILLED") -> int:
        stale = self.child_runs("RUNNING")
        for run in stale:
            self.client.set_terminated(run.info.run_id, status)
        return len(stale)

    def record(self, child: Child, code: int, seconds: float, log_path: Path) -> None:
        runs = self.child_runs(child=child)
        if not runs and code != 0:  # died before it could open its own run
            run = self.client.create_run(
                self.experiment_id(),
                run_name=child.name,
                tags={"mlflow.parentRunId": self.parent_id, **self.child_tags(child)},
            )
            runs = [self.client.get_run(run.info.run_id)]
        for run in runs:
            # this attempt's run: not yet recorded, and not an older attempt marked KILLED
            if WALL_TAG in run.data.tags or run.info.status == "KILLED":
                continue
            run_id = run.info.run_id
            self.client.set_tag(run_id, WALL_TAG, f"{seconds:.1f}")
            if log_path.is_file():
                self.client.log_artifact(run_id, str(log_path), "logs")
            if code != 0:
                self.client.set_tag(run_id, ERROR_TAG, f"exit code {code}\n{log_tail(log_path)}")
                self.client.set_terminated(run_id, "FAILED")

    def record_interrupted_finishers(self, children: list[Child]) -> None:
        """A child can finish in the instant between its end and the runner's bookkeeping (a
        Ctrl-C there): its FINISHED run then lacks the wall-time tag and the log. Add both now,
        from the run's own times and the log file the child wrote."""
        by_hash = {c.config_hash: c for c in children}
        for run in self.child_runs("FINISHED"):
            child = by_hash.get(run.data.tags.get(HASH_TAG))
            if child is None or WALL_TAG in run.data.tags:
                continue
            seconds = max(
                0.0, ((run.info.end_time or run.info.start_time) - run.info.start_time) / 1000
            )
            self.record(child, 0, seconds, (self.log_dir / f"{child.name}.log").resolve())

    def child_tags(self, child: Child) -> dict[str, str]:
        return {
            SWEEP_TAG: self.sweep.name,
            VARIANT_TAG: child.variant,
            SEED_TAG: child.seed_label,
            HASH_TAG: child.config_hash,
        }

    # ---- running -----------------------------------------------------------------------------
    def checkpoint_dir(self, child: Child) -> Path:
        return child_checkpoint_dir(self.sweep.name, child)

    def command(self, child: Child) -> list[str]:
        import json

        ckpt_dir = self.checkpoint_dir(child)
        cmd = [
            sys.executable,
            "-m",
            "intentlab",
            "fit",
            *child.cli_args(),
            "--trainer.logger.init_args.experiment_name",
            self.sweep.name,
            "--trainer.logger.init_args.run_name",
            child.name,
            "--trainer.logger.init_args.tags",
            json.dumps(self.child_tags(child)),
            "--trainer.logger.init_args.parent_run_id",
            self.parent_id,
            "--checkpoint.dirpath",
            str(ckpt_dir),
            "--trainer.enable_progress_bar",
            "false",
        ]
        if newest_resume_point(ckpt_dir) is not None:
            # a killed attempt got this far: resume it, same MLflow run
            cmd += [
                "--ckpt_path",
                "last",
            ]
        return cmd

    def set_aside_foreign_checkpoint(self, child: Child) -> None:
        """Before launching ``child``: move its checkpoint folder to ``<dir>.superseded-<time>``
        when its ``last.ckpt`` is not resumable under this parent, so the child starts afresh."""
        ckpt_dir = self.checkpoint_dir(child)
        last = newest_resume_point(ckpt_dir)
        if last is None or self.resumable(last):
            return
        superseded = ckpt_dir.with_name(
            f"{ckpt_dir.name}.superseded-{time.strftime('%Y%m%d-%H%M%S')}"
        )
        ckpt_dir.rename(superseded)
        print(
            f"{child.name}: {last} belongs to a run outside this sweep run (or one that finished); "
            f"it is kept as {superseded} and {child.name} starts afresh",
            file=sys.stderr,
        )

    def resumable(self, last: Path) -> bool:
        """Whether ``last`` is the checkpoint of an unfinished child of this parent run. A child of
        an earlier parent (the sweep file has changed since, e.g. more seeds) is not resumed: that
        would train nothing more and log into the old parent's run."""
        from intentlab.cli import run_id_from_checkpoint

        try:
            run_id = run_id_from_checkpoint(last)
            run = self.client.get_run(run_id) if run_id else None
        except Exception:  # unreadable checkpoint, or its run was deleted from the store
            return False
        return (
            run is not None
            and run.info.lifecycle_stage == "active"
            and run.info.status != "FINISHED"
            and run.data.tags.get("mlflow.parentRunId") == self.parent_id
        )

    def next_ready(
        self, todo: deque, finished: set[str], failed: set[str], counts: Counts, bar
    ) -> Child | None:
        """Take the first child of ``todo`` whose checkpoint sources have finished (None if none is
        ready yet); a child whose source failed is dropped as failed."""
        for child in list(todo):
            sources = [self.children_by_name[name] for name in child.needs.values()]
            if any(s.name in failed for s in sources):
                todo.remove(child)
                counts.failed += 1
                failed.add(child.name)
                because = ", ".join(s.name for s in sources if s.name in failed)
                bar.write(f"FAILED {child.name}: not run, because {because} failed")
                bar.update(1)
                continue
            if all(s.config_hash in finished for s in sources):
                todo.remove(child)
                try:  # best.ckpt, also of a source whose folder was written without it
                    for source in sources:
                        best_checkpoint(self.checkpoint_dir(source))
                except OSError as err:  # none known, or a folder that cannot be written
                    counts.failed += 1
                    failed.add(child.name)
                    bar.write(f"FAILED {child.name}: not run: {err}")
                    bar.update(1)
                    continue
                return child
        return None

    def show_status(self, counts: Counts, running: dict, bar) -> None:
        """Redraw the terminal's bar, or (``bar`` None: stderr is a file) print one status line."""
        if bar is not None:
            bar.set_postfix(
                done=counts.done,
                running=counts.running,
                failed=counts.failed,
                left=counts.left,
                skipped=counts.skipped,
                refresh=False,
            )
            bar.refresh()
            return
        children_now = [RunningChild(c.name, t, log) for c, t, log in running.values()]
        line = status_line(
            self.sweep.name,
            counts.total,
            counts.skipped + counts.done,
            counts.failed,
            counts.left,
            children_now,
        )
        print(line, file=sys.stderr, flush=True)

    def run(self) -> Counts:
        """Run the children not yet finished, holding the sweep's lock (a second runner is refused)."""
        from intentlab.sweep_lock import SweepLock, lock_path

        with SweepLock(lock_path(self.sweep.name, self.tracking_uri), self.sweep.name):
            return self._run()

    def _run(self) -> Counts:
        self.open_parent()
        stale = self.mark_running_children("KILLED")
        if stale:
            print(
                f"marked {stale} child run(s) left RUNNING by an earlier runner as KILLED",
                flush=True,
            )
        children = self.children
        self.record_interrupted_finishers(children)
        finished = {r.data.tags.get(HASH_TAG) for r in self.child_runs("FINISHED")}
        from intentlab.sweep_reuse import adopt_children

        missing = [c for c in children if c.config_hash not in finished]
        finished |= {c.config_hash for c in adopt_children(self, missing)}
        if self.only is not None:
            children = [c for c in children if c.name in self.only]
        todo = deque(c for c in children if c.config_hash not in finished)
        counts = Counts(total=len(children), skipped=len(children) - len(todo))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        executor = make_executor(
            self.executor_kind, self.log_dir / ".submitit", self.timeout_min, self.slurm
        )
        env = {"OMP_NUM_THREADS": str(self.threads), "MKL_NUM_THREADS": str(self.threads)}
        running: dict[Any, tuple[Child, float, Path]] = {}
        failed: set[str] = set()
        status = "KILLED"
        interactive = sys.stderr.isatty()  # a terminal gets a bar, a log file plain lines
        bar = tqdm(
            total=counts.total,
            initial=counts.skipped,
            desc=self.sweep.name,
            unit="run",
            dynamic_ncols=True,
            disable=not interactive,
        )
        throttle = Throttle(1.0 if interactive else STATUS_EVERY_S)
        try:
            while todo or running:
                while todo and len(running) < self.workers:
                    child = self.next_ready(todo, finished, failed, counts, bar)
                    if child is None:
                        break
                    log_path = (self.log_dir / f"{child.name}.log").resolve()
                    self.set_aside_foreign_checkpoint(child)
                    job = executor.submit(
                        run_child_process, self.command(child), str(log_path), env
                    )
                    running[job] = (child, time.time(), log_path)
                if todo and not running:  # cannot happen when sources come first; never spin
                    raise RuntimeError(
                        f"{[c.name for c in todo]} wait for checkpoints that no run will produce"
                    )
                for job in [j for j in running if j.done()]:
                    child, started, log_path = running.pop(job)
                    try:
                        code = int(job.result())
                    except Exception as err:  # the job itself broke (scheduler, pickling, ...)
                        with open(log_path, "a") as log:
                            log.write(f"\njob failed: {err}\n")
                        code = -1
                    self.record(child, code, time.time() - started, log_path)
                    if code == 0:
                        counts.done += 1
                        finished.add(child.config_hash)
                    else:
                        counts.failed += 1
                        failed.add(child.name)
                        bar.write(f"FAILED {child.name} (exit {code}); log: {log_path}")
                    bar.update(1)
                counts.running = len(running)
                state = (counts.done, counts.running, counts.failed, counts.left)
                if throttle.due(state):
                    self.show_status(counts, running, bar if interactive else None)
                if running:
                    time.sleep(self.poll_s)
            status = "FINISHED" if counts.failed == 0 else "FAILED"
            if status == "FINISHED" and self.only is not None:
                status = "KILLED"  # the sweep is not whole until the other variants have run
        except KeyboardInterrupt:
            bar.write("interrupted: cancelling the children in flight")
            for job in running:
                job.cancel(check=False)
            deadline = time.time() + 60
            while any(not j.done() for j in running) and time.time() < deadline:
                time.sleep(0.2)
            raise
        finally:
            bar.close()
            if status == "KILLED":
                self.mark_running_children("KILLED")
            self.client.set_terminated(self.parent_id, status)
        return counts
