"""Adopt finished children of other sweeps instead of training them again (``reuse:``).

A sweep file may name other sweep files::

    reuse: [configs/sweeps/reach_snn_temperature_cpu.yaml]

Before training, every child of this sweep that has not finished here is looked up in those
sweeps by its *lineage key* (:func:`lineage_key`): the hash of its resolved config in which every
checkpoint it takes from an upstream child is replaced by that child's lineage key. A checkpoint
path names its sweep, the settings behind it do not, so two children with one key have the same
settings, the same seed and the same upstream training; on CPU that is the same run, bit for bit.
A match whose run FINISHED in the other sweep and whose checkpoint folder is still there is
adopted (:func:`adopt`): its MLflow run (parameters, tags, every metric's history, artifacts) is
copied into this sweep under this sweep's parent, tagged ``reused_from`` with the source run's
id, and its checkpoint folder is copied (hard links where the file system allows) to this sweep's
folder, so the variants that start from it find its ``best.ckpt``. Anything else is trained.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
from pathlib import Path

from intentlab.best_checkpoint import link_or_copy
from intentlab.sweep import HASH_TAG, SWEEP_TAG, WALL_TAG, Child, Sweep, child_checkpoint_dir

REUSED_TAG = "reused_from"
METRICS_PER_BATCH = 1000  # MLflow's log_batch limit


def lineage_key(resolved: str, checkpoint_paths: dict[str, str]) -> str:
    """The hash of a child's resolved config (``resolved``, the YAML dump) with each upstream
    checkpoint path (path -> that upstream child's lineage key) replaced by the upstream's key."""
    for path, upstream_key in checkpoint_paths.items():
        resolved = resolved.replace(path, f"<checkpoint of {upstream_key}>")
    return hashlib.sha256(resolved.encode()).hexdigest()[:16]


def reusable_children(sweep: Sweep) -> dict[str, tuple[str, Child]]:
    """Lineage key -> (sweep name, child) over the sweeps that ``sweep`` reuses, resolved here (no
    data, no training); a named sweep that no longer validates is refused, naming it."""
    from intentlab.sweep import resolve

    found: dict[str, tuple[str, Child]] = {}
    for path in sweep.reuse:
        other = Sweep.load(path)
        children, errors = resolve(other)
        if errors:
            raise ValueError(
                f"{sweep.path}: reuse names {path}, whose children no longer validate:\n  "
                + "\n  ".join(errors)
            )
        for child in children:
            found.setdefault(child.lineage_key, (other.name, child))
    return found


def finished_source(client, sweep_name: str, child: Child):
    """The FINISHED run of ``child`` in sweep ``sweep_name`` (the newest), or None."""
    experiment = client.get_experiment_by_name(sweep_name)
    if experiment is None:
        return None
    runs = client.search_runs(
        [experiment.experiment_id],
        f"tags.{HASH_TAG} = '{child.config_hash}' and tags.{SWEEP_TAG} = '{sweep_name}' "
        "and attributes.status = 'FINISHED'",
        order_by=["start_time DESC"],
        max_results=1,
    )
    return runs[0] if runs else None


def copy_folder(source: Path, target: Path) -> None:
    """``source`` to ``target`` by hard links (a copy where links fail), through a temporary
    sibling renamed at the end, so a stopped copy leaves no half folder under ``target``."""
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    partial.rmdir()

    shutil.copytree(source, partial, copy_function=link_or_copy)
    partial.rename(target)


def adopt(client, experiment_id: str, parent_id: str, tags: dict[str, str], source) -> str:
    """Copy the MLflow run ``source`` into ``experiment_id`` under ``parent_id`` with ``tags`` (the
    child's sweep, variant, seed and hash) and ``reused_from``; returns the new run's id."""
    from mlflow.entities import Metric, Param, RunTag

    kept = {
        k: v
        for k, v in source.data.tags.items()
        if not k.startswith("mlflow.") and k not in tags and k != REUSED_TAG
    }
    run = client.create_run(
        experiment_id,
        start_time=source.info.start_time,
        tags={
            **kept,
            **tags,
            "mlflow.parentRunId": parent_id,
            REUSED_TAG: source.info.run_id,
        },
        run_name=source.info.run_name,
    )
    run_id = run.info.run_id
    params = [Param(k, v) for k, v in source.data.params.items()]
    for start in range(0, len(params), 100):
        client.log_batch(run_id, params=params[start : start + 100])
    metrics = [
        Metric(m.key, m.value, m.timestamp, m.step)
        for key in source.data.metrics
        for m in client.get_metric_history(source.info.run_id, key)
    ]
    for start in range(0, len(metrics), METRICS_PER_BATCH):
        client.log_batch(run_id, metrics=metrics[start : start + METRICS_PER_BATCH])
    with tempfile.TemporaryDirectory() as folder:
        if client.list_artifacts(source.info.run_id):
            local = client.download_artifacts(source.info.run_id, "", folder)
            client.log_artifacts(run_id, local)
    if WALL_TAG in source.data.tags:  # the source's own training time, not the copy's
        client.log_batch(run_id, tags=[RunTag(WALL_TAG, source.data.tags[WALL_TAG])])
    client.set_terminated(run_id, "FINISHED", end_time=source.info.end_time)
    return run_id


def adopt_children(runner, todo: list[Child]) -> list[Child]:
    """Adopt every child of ``todo`` that a reused sweep has finished (see the module); returns
    the adopted ones, each with its run under ``runner``'s parent and its checkpoint folder."""
    if not runner.sweep.reuse or not todo:
        return []
    sources = reusable_children(runner.sweep)
    adopted = []
    for child in todo:
        match = sources.get(child.lineage_key)
        if match is None:
            continue
        sweep_name, source_child = match
        source = finished_source(runner.client, sweep_name, source_child)
        source_dir = child_checkpoint_dir(sweep_name, source_child)
        if source is None or not (source_dir / "last.ckpt").is_file():
            continue
        target = runner.checkpoint_dir(child)
        if target.exists():  # a killed attempt of this child: the finished source replaces it
            shutil.rmtree(target)
        copy_folder(source_dir, target)
        run_id = adopt(
            runner.client,
            runner.experiment_id(),
            runner.parent_id,
            runner.child_tags(child),
            source,
        )
        print(
            f"{child.name}: reused {sweep_name}'s {source_child.name} (run {source.info.run_id}) "
            f"as run {run_id}",
            flush=True,
        )
        adopted.append(child)
    return adopted
