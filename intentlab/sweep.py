"""``intentlab sweep FILE.yaml``: turn a base experiment into (variant x seed) child runs under one
MLflow parent run, run them, and end with the report table.

A sweep file::

    name: goal-methods-cpu               # the MLflow experiment holding parent and children
    base: [configs/isnn/goal/base.yaml]  # config files every child starts from
    variants:                            # name -> extra config files and/or dotted overrides
      ids: {configs: [configs/isnn/goal/ids.yaml]}
      ids-alpha0.4: {configs: [configs/isnn/goal/ids.yaml], overrides: {model.init_args.alpha: 0.4}}
    grid:                                # optional: every variant is crossed with every combination
      data.init_args.num_targets: [2, 3, 5]
    seeds: [0, 1]                        # each sets seed_everything (the data set stays the same)
    metrics: [test/min_dist, test/coverage]   # report columns, in this order
    overrides: {trainer.max_epochs: 10}  # optional: applied to every child

Each child is one ``intentlab fit`` process, tagged with the sweep name, variant, seed and a hash
of its resolved settings.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

SWEEP_TAG, VARIANT_TAG, SEED_TAG, HASH_TAG = "sweep", "variant", "seed", "config_hash"
PARENT_TAG, WALL_TAG = "sweep_parent", "wall_time_s"


@dataclass(frozen=True)
class Child:
    variant: str
    seed: int
    configs: tuple[str, ...]
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.variant}-seed{self.seed}"

    @property
    def config_hash(self) -> str:
        texts = [Path(c).read_text() for c in self.configs]
        blob = json.dumps({"configs": texts, "overrides": self.overrides, "seed": self.seed}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def cli_args(self) -> list[str]:
        args: list[str] = []
        for c in self.configs:
            args += ["--config", c]
        for key, value in self.overrides.items():
            args += [f"--{key}", value if isinstance(value, str) else json.dumps(value)]
        return args


@dataclass
class Sweep:
    name: str
    base: list[str]
    variants: dict[str, dict[str, Any]]
    seeds: list[int]
    metrics: list[str]
    grid: dict[str, list[Any]] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @classmethod
    def load(cls, path: str | Path) -> "Sweep":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"sweep file {path} does not exist")
        raw = yaml.safe_load(path.read_text()) or {}
        known = {"name", "base", "variants", "seeds", "metrics", "grid", "overrides"}
        unknown = set(raw) - known
        if unknown:
            raise ValueError(f"{path}: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")
        for key in ("name", "variants", "metrics"):
            if not raw.get(key):
                raise ValueError(f"{path}: '{key}' is required")
        base = raw.get("base") or []
        for variant, spec in raw["variants"].items():
            spec = spec or {}
            bad = set(spec) - {"configs", "overrides"}
            if bad:
                raise ValueError(f"{path}: variant '{variant}' has unknown key(s) {sorted(bad)}; use 'configs' and 'overrides'")
            for c in [*base, *spec.get("configs", [])]:
                if not Path(c).is_file():
                    raise FileNotFoundError(f"{path}: variant '{variant}' names config {c}, which does not exist")
            raw["variants"][variant] = spec
        return cls(
            name=raw["name"], base=list(base), variants=raw["variants"], seeds=list(raw.get("seeds") or [0]),
            metrics=list(raw["metrics"]), grid=dict(raw.get("grid") or {}), overrides=dict(raw.get("overrides") or {}),
            path=path,
        )

    def children(self) -> list[Child]:
        out = []
        grid_keys = list(self.grid)
        for variant, spec in self.variants.items():
            for values in itertools.product(*(self.grid[k] for k in grid_keys)) if grid_keys else [()]:
                suffix = ",".join(f"{k.split('.')[-1]}={v}" for k, v in zip(grid_keys, values))
                name = f"{variant}@{suffix}" if suffix else variant
                for seed in self.seeds:
                    overrides = {**self.overrides, **dict(zip(grid_keys, values)), **spec.get("overrides", {})}
                    overrides["seed_everything"] = seed
                    out.append(Child(name, seed, tuple([*self.base, *spec.get("configs", [])]), overrides))
        return out


def child_command(sweep: Sweep, child: Child, parent_run_id: str | None) -> list[str]:
    tags = {SWEEP_TAG: sweep.name, VARIANT_TAG: child.variant, SEED_TAG: str(child.seed), HASH_TAG: child.config_hash}
    cmd = [sys.executable, "-m", "intentlab", "fit", *child.cli_args(),
           "--trainer.logger.init_args.experiment_name", sweep.name,
           "--trainer.logger.init_args.run_name", child.name,
           "--trainer.logger.init_args.tags", json.dumps(tags),
           "--trainer.enable_progress_bar", "false"]
    if parent_run_id:
        cmd += ["--trainer.logger.init_args.parent_run_id", parent_run_id]
    return cmd


def start_parent(sweep: Sweep) -> str:
    from mlflow import MlflowClient

    from intentlab.tracking import default_artifact_location, git_state, tracking_uri

    uri = tracking_uri()
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(sweep.name)
    exp_id = exp.experiment_id if exp else client.create_experiment(sweep.name, default_artifact_location(uri, sweep.name))
    run = client.create_run(exp_id, run_name=f"{sweep.name} (sweep)",
                            tags={PARENT_TAG: sweep.name, SWEEP_TAG: sweep.name, **git_state()})
    if sweep.path is not None:
        client.log_artifact(run.info.run_id, str(sweep.path))
    return run.info.run_id


def find_child_runs(client, parent_run_id: str, child: Child):
    """The MLflow runs of ``child`` under the parent (normally one)."""
    run = client.get_run(parent_run_id)
    query = (f"tags.`mlflow.parentRunId` = '{parent_run_id}' and tags.{VARIANT_TAG} = '{child.variant}' "
             f"and tags.{SEED_TAG} = '{child.seed}'")
    return client.search_runs([run.info.experiment_id], query)


def record_wall_time(client, parent_run_id: str, child: Child, seconds: float) -> None:
    """The child's process wall time (start-up, data and test included), as tag ``wall_time_s``."""
    for found in find_child_runs(client, parent_run_id, child):
        client.set_tag(found.info.run_id, WALL_TAG, f"{seconds:.1f}")


def run(sweep: Sweep, log_dir: Path) -> tuple[str, list[tuple[Child, int, float]]]:
    from mlflow import MlflowClient

    from intentlab.tracking import tracking_uri

    parent = start_parent(sweep)
    client = MlflowClient(tracking_uri())
    children = sweep.children()
    results: list[tuple[Child, int, float]] = []
    log_dir.mkdir(parents=True, exist_ok=True)
    started = time.time()
    status = "KILLED"  # until the loop completes
    try:
        for i, child in enumerate(children, 1):
            log_path = log_dir / f"{child.name}.log"
            print(f"[{i}/{len(children)}] {child.name}  (log: {log_path})", flush=True)
            t0 = time.time()
            with open(log_path, "w") as log:
                code = subprocess.run(child_command(sweep, child, parent), stdout=log, stderr=subprocess.STDOUT).returncode
            results.append((child, code, time.time() - t0))
            record_wall_time(client, parent, child, time.time() - t0)
            elapsed = time.time() - started
            eta = elapsed / i * (len(children) - i)
            print(f"    {'done' if code == 0 else f'FAILED (exit {code})'} in {time.time() - t0:.0f}s; "
                  f"elapsed {elapsed / 60:.1f} min, about {eta / 60:.1f} min left", flush=True)
        status = "FINISHED" if all(code == 0 for _, code, _ in results) else "FAILED"
    finally:
        client.set_terminated(parent, status)
    return parent, results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="intentlab sweep", description=__doc__.split("\n\n")[0])
    parser.add_argument("file", help="sweep YAML")
    parser.add_argument("--dry-run", action="store_true", help="print the children and their overrides, run nothing")
    parser.add_argument("--log-dir", default=None, help="folder for the children's logs (default: logs/<sweep name>)")
    args = parser.parse_args(argv)
    sweep = Sweep.load(args.file)
    children = sweep.children()
    if args.dry_run:
        for child in children:
            print(child.name, " ".join(child.cli_args()))
        print(f"{len(children)} children")
        return
    parent, results = run(sweep, Path(args.log_dir or Path("logs") / sweep.name))
    total = sum(t for _, _, t in results)
    print(f"\nsweep {sweep.name}: {sum(c == 0 for _, c, _ in results)}/{len(results)} children finished, "
          f"{total / 60:.1f} min of child wall time")
    from intentlab.report import main as report_main

    report_main([sweep.name])
