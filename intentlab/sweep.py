"""``intentlab sweep FILE.yaml``: turn a base experiment into (variant x seed) child runs under one
MLflow parent run, run them, and end with the report table.

A sweep file::

    name: goal-methods-cpu               # the MLflow experiment holding parent and children
    base: [configs/isnn/goal/base.yaml]  # config files every child starts from
    variants:                            # name -> extra config files and/or dotted overrides
      ids: {configs: [configs/isnn/goal/ids.yaml]}
      ids-alpha0.4: {configs: [configs/isnn/goal/ids.yaml], overrides: {model.init_args.alpha: 0.4}}
      ids-pretrained:                    # a variant can start from another variant's checkpoint:
        configs: [configs/isnn/goal/ids.yaml]
        checkpoints: {model.init_args.init_trunk_from: nn}  # key <- best.ckpt of nn, same seed
        restarts: 3                      # optional: 3 children per seed, all from that seed's nn
    grid:                                # optional: every variant is crossed with every combination
      data.init_args.num_targets: [2, 3, 5]
    seeds: [0, 1]                        # each sets seed_everything (the data set stays the same)
    metrics: [test/min_dist, test/coverage]   # report columns, in this order
    reference: nn                        # optional: the report tests every variant against it
    overrides: {trainer.max_epochs: 10}  # optional: applied to every child; in a string value
                                         # "{seed}" is the child's seed (a per-seed file)
    reuse: [configs/sweeps/other.yaml]   # optional: adopt the same children finished there

Each child is one ``intentlab fit`` process, tagged with the sweep name, variant, seed and a hash
of its resolved settings. A variant with ``checkpoints`` runs only after the child it names (same
seed, same grid point) has finished, and starts from that child's ``best.ckpt``: its state
selected by the checkpoint monitor, the one its test numbers come from
(:mod:`intentlab.model_checkpoint`); the named variant must come earlier in the file.

``restarts: R`` gives a variant R children per seed: restart r trains with seed_everything =
seed + 1000 r (r = 0 is the plain child) and takes its checkpoints from the same upstream child
as the others, so e.g. 2 seeds x 3 restarts are 3 I-SNN seeds on each of 2 NN trunks. Their seed
tag is ``<seed>r<r>`` (``<seed>`` for r = 0), so the report counts each restart once.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from intentlab.best_checkpoint import BEST_FILE
from intentlab.metric_names import checked_metric_name

SWEEP_TAG, VARIANT_TAG, SEED_TAG, HASH_TAG = "sweep", "variant", "seed", "config_hash"
PARENT_TAG, WALL_TAG, SWEEP_HASH_TAG = "sweep_parent", "wall_time_s", "sweep_hash"
TRAIN_TIME_TAG = "train_time_s"  # a fit's training seconds over all attempts (training_clock.py)
# the seconds a clock saw after a resume from a checkpoint without one: a lower bound
TRAIN_TIME_PARTIAL_TAG = "train_time_partial_s"
SEED_FIELD = "{seed}"  # in a string override: the child's seed (restarts share their seed's)
RESTART_SEED_STEP = 1000  # restart r of seed s trains with seed_everything = s + 1000 r


@dataclass
class Child:
    """One (variant, seed) run. ``config_hash`` is the hash of its resolved config, set by
    :func:`resolve` (every default filled in, so a changed default also changes the hash)."""

    variant: str
    seed: int
    configs: tuple[str, ...]
    overrides: dict[str, Any] = field(default_factory=dict)
    config_hash: str = ""
    # override key -> name of the child whose checkpoint it gets
    needs: dict[str, str] = field(default_factory=dict)
    restart: int = 0  # the variant's restart r of this seed (seed_everything = seed + 1000 r)
    # config_hash with upstream checkpoint paths replaced by their children's keys (sweep_reuse)
    lineage_key: str = ""

    @property
    def seed_label(self) -> str:
        """The seed tag: ``<seed>``, or ``<seed>r<restart>`` for a restart."""
        return f"{self.seed}r{self.restart}" if self.restart else str(self.seed)

    @property
    def name(self) -> str:
        return f"{self.variant}-seed{self.seed_label}"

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
    reference: str | None = None
    reuse: list[str] = field(default_factory=list)

    @classmethod
    def load(cls, path: str | Path, check_configs: bool = True) -> Sweep:
        """Read and check a sweep file; ``check_configs=False`` skips the check that the config
        files exist (a sweep file read back from a run, on another machine)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"sweep file {path} does not exist")
        raw = yaml.safe_load(path.read_text()) or {}
        known = {
            "name",
            "base",
            "variants",
            "seeds",
            "metrics",
            "grid",
            "overrides",
            "reference",
            "reuse",
        }
        unknown = set(raw) - known
        if unknown:
            raise ValueError(f"{path}: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")
        for key in ("name", "variants", "metrics"):
            if not raw.get(key):
                raise ValueError(f"{path}: '{key}' is required")
        base = raw.get("base") or []
        earlier: list[str] = []
        for variant, spec in raw["variants"].items():
            spec = spec or {}
            bad = set(spec) - {"configs", "overrides", "checkpoints", "restarts"}
            if bad:
                raise ValueError(
                    f"{path}: variant '{variant}' has unknown key(s) {sorted(bad)}; "
                    "use 'configs', 'overrides', 'checkpoints' and 'restarts'"
                )
            restarts = spec.get("restarts", 1)
            if not isinstance(restarts, int) or isinstance(restarts, bool) or restarts < 1:
                raise ValueError(
                    f"{path}: variant '{variant}' has restarts={restarts!r}; "
                    "use a whole number >= 1 (children per seed)"
                )
            for key, upstream in (spec.get("checkpoints") or {}).items():
                if upstream not in earlier:
                    raise ValueError(
                        f"{path}: variant '{variant}' takes {key} from variant '{upstream}', which is not "
                        f"declared before it; variants declared before it: {earlier or 'none'}"
                    )
            earlier.append(variant)
            for c in [*base, *spec.get("configs", [])] if check_configs else []:
                if not Path(c).is_file():
                    raise FileNotFoundError(
                        f"{path}: variant '{variant}' names config {c}, which does not exist"
                    )
            raw["variants"][variant] = spec
        reference = raw.get("reference")
        if reference is not None and str(reference).split("@")[0] not in raw["variants"]:
            raise ValueError(
                f"{path}: reference {reference!r} is not a variant; variants: {sorted(raw['variants'])}"
            )
        reuse = raw.get("reuse") or []
        if not isinstance(reuse, list) or not all(isinstance(r, str) for r in reuse):
            raise ValueError(f"{path}: 'reuse' must be a list of sweep files, got {reuse!r}")
        for other in reuse if check_configs else []:
            if not Path(other).is_file():
                raise FileNotFoundError(
                    f"{path}: reuse names sweep file {other}, which does not exist"
                )
        return cls(
            name=raw["name"],
            base=list(base),
            variants=raw["variants"],
            seeds=list(raw.get("seeds") or [0]),
            metrics=[checked_metric_name(str(m), str(path)) for m in raw["metrics"]],
            grid=dict(raw.get("grid") or {}),
            overrides=dict(raw.get("overrides") or {}),
            path=path,
            reference=None if reference is None else str(reference),
            reuse=[str(r) for r in reuse],
        )

    def children(self) -> list[Child]:
        """Seed-major: every (variant, grid point) of the first seed, then of the next, so that a
        sweep stopped early leaves whole comparisons rather than all seeds of one variant."""
        out = []
        grid_keys = list(self.grid)
        for seed in self.seeds:
            for variant, spec in self.variants.items():
                for values in (
                    itertools.product(*(self.grid[k] for k in grid_keys)) if grid_keys else [()]
                ):
                    suffix = ",".join(f"{k.split('.')[-1]}={v}" for k, v in zip(grid_keys, values))
                    name = f"{variant}@{suffix}" if suffix else variant
                    overrides = with_seed(
                        {
                            **self.overrides,
                            **dict(zip(grid_keys, values)),
                            **spec.get("overrides", {}),
                        },
                        seed,
                    )
                    needs = {
                        key: (f"{up}@{suffix}" if suffix else up) + f"-seed{seed}"
                        for key, up in (spec.get("checkpoints") or {}).items()
                    }
                    for restart in range(spec.get("restarts", 1)):
                        out.append(
                            Child(
                                name,
                                seed,
                                tuple([*self.base, *spec.get("configs", [])]),
                                {
                                    **overrides,
                                    "seed_everything": seed + RESTART_SEED_STEP * restart,
                                },
                                needs=dict(needs),
                                restart=restart,
                            )
                        )
        return out


def with_seed(overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    """``overrides`` with ``{seed}`` in a string value replaced by the child's seed (a per-seed
    file, e.g. ``model.init_args.discovery_from: states/seed{seed}.pt``); other values as given."""
    return {
        k: v.replace(SEED_FIELD, str(seed)) if isinstance(v, str) else v
        for k, v in overrides.items()
    }


def child_checkpoint_dir(sweep_name: str, child: Child) -> Path:
    """Where a child's checkpoints go (its hash in the name: a changed config never resumes an old run)."""
    return Path("checkpoints") / sweep_name / f"{child.name}-{child.config_hash[:8]}"


def content_hash(name: str, children: list[Child]) -> str:
    """Hash of a sweep's resolved children; the parent run is keyed by it."""
    blob = json.dumps([name, *(c.config_hash for c in children)])
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def resolve(sweep: Sweep) -> tuple[list[Child], list[str]]:
    """Parse and instantiate every child's config (no data, no training).

    Returns the children with their ``config_hash`` set, and one error line per invalid child.
    """
    import contextlib
    import io
    import logging

    from intentlab.cli import IntentlabCLI
    from intentlab.sweep_reuse import lineage_key

    children, errors = sweep.children(), []
    parser = None
    lightning_log = logging.getLogger("lightning.pytorch")
    level = lightning_log.level
    lightning_log.setLevel(logging.WARNING)  # no "GPU available ..." banner per child
    by_name = {c.name: c for c in children}
    for child in children:
        upstream_paths = {}
        for key, upstream in child.needs.items():  # resolved earlier: its hash is known
            path = str(child_checkpoint_dir(sweep.name, by_name[upstream]) / BEST_FILE)
            child.overrides[key] = path
            upstream_paths[path] = by_name[upstream].lineage_key
        args = child.cli_args()
        stderr = io.StringIO()
        try:
            with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
                if parser is None:
                    parser = IntentlabCLI(args=args, run=False).parser
                config = parser.parse_args(args)
                parser.instantiate_classes(config)
            resolved = parser.dump(config, skip_unset=False)
            child.config_hash = hashlib.sha256(resolved.encode()).hexdigest()[:16]
            child.lineage_key = lineage_key(resolved, upstream_paths)
        except SystemExit:
            lines = stderr.getvalue().strip().splitlines()
            errors.append(f"{child.name}: {lines[-1] if lines else 'invalid config'}")
        except Exception as err:  # constructor checks (e.g. alpha below 1/N)
            errors.append(f"{child.name}: {type(err).__name__}: {err}")
    lightning_log.setLevel(level)
    return children, errors


def main(argv: list[str] | None = None) -> None:
    from intentlab.sweep_runner import SweepRunner, default_workers

    parser = argparse.ArgumentParser(prog="intentlab sweep", description=__doc__.split("\n\n")[0])
    parser.add_argument("file", help="sweep YAML")
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="validate every child's config, print them, run nothing",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help=f"children in flight at once (default here: {default_workers()}, i.e. cores / 2)",
    )
    parser.add_argument(
        "--executor",
        choices=["local", "slurm", "debug"],
        default="local",
        help="submitit executor: local processes, SLURM jobs, or in-process debugging",
    )
    parser.add_argument(
        "--slurm",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="SlurmExecutor parameter, e.g. --slurm partition=gpu --slurm time=120 (repeatable)",
    )
    parser.add_argument(
        "--timeout-min",
        type=int,
        default=24 * 60,
        help="time limit of one child in minutes (default: one day)",
    )
    parser.add_argument(
        "--log-dir",
        default=None,
        help="folder for the children's logs (default: logs/<sweep name>)",
    )
    parser.add_argument(
        "--no-report", action="store_true", help="do not print the report at the end"
    )
    parser.add_argument(
        "--only",
        default=None,
        metavar="VARIANT[,VARIANT]",
        help="run only these variants' children (and the upstream children they start from), "
        "for example the comparison that matters first; the rest run when the sweep is run "
        "again without --only",
    )
    parser.add_argument(
        "--retest",
        default=None,
        metavar="CHILD[,CHILD]",
        help="test these finished children's best.ckpt again under their own configuration, "
        "each a run in the experiment <name>-retest (for metrics added since they ran; then "
        "`intentlab report FILE --retests`); --KEY VALUE options after it are passed to "
        "`intentlab test`, e.g. --model.init_args.figure_clips 1 (intentlab/sweep_retest.py)",
    )
    args, passed_on = parser.parse_known_args(argv)
    if passed_on and not args.retest:
        parser.error(f"unrecognized arguments: {' '.join(passed_on)}")
    sweep = Sweep.load(args.file)
    print(f"validating {len(sweep.children())} child configs ...", flush=True)
    children, errors = resolve(sweep)
    if errors:
        raise SystemExit("invalid sweep, nothing was run:\n  " + "\n  ".join(errors))
    if args.dry_run:
        from intentlab.sweep_reuse import reusable_children

        same = reusable_children(sweep)
        for child in children:
            other = same.get(child.lineage_key)
            reused = (
                f"  (as {other[0]}'s {other[1].name}: reused if finished there)" if other else ""
            )
            print(f"{child.name}  [{child.config_hash}]{reused}  {' '.join(child.cli_args())}")
        print(f"{len(children)} children, all configs valid")
        return
    if args.retest:
        from intentlab.sweep_retest import check_options, retest_children, run_retests
        from intentlab.sweep_runner import threads_per_child

        try:
            check_options(passed_on)
            chosen = retest_children(children, args.retest.split(","), sweep)
        except ValueError as err:
            raise SystemExit(f"intentlab sweep: {err}") from None
        failed = run_retests(sweep, chosen, passed_on, threads_per_child(1))
        print(
            f"retested {len(chosen) - failed} of {len(chosen)}; the table with them: "
            f"intentlab report {args.file} --retests"
        )
        raise SystemExit(1 if failed else 0)
    slurm = dict(kv.split("=", 1) for kv in args.slurm)
    only = [v.strip() for v in args.only.split(",") if v.strip()] if args.only else None
    try:
        runner = SweepRunner(
            sweep,
            children,
            workers=args.workers,
            executor=args.executor,
            slurm=slurm,
            timeout_min=args.timeout_min,
            log_dir=Path(args.log_dir) if args.log_dir else None,
            only=only,
        )
    except ValueError as err:  # an --only variant the sweep does not have
        raise SystemExit(f"intentlab sweep: {err}") from None
    started = time.time()
    from intentlab.sweep_lock import SweepAlreadyRunning

    try:
        counts = runner.run()
    except SweepAlreadyRunning as err:
        raise SystemExit(f"intentlab sweep: {err}") from None
    except KeyboardInterrupt:
        print(
            "\ninterrupted: the children in flight were stopped and marked KILLED; "
            "run the same command again to finish the missing ones",
            file=sys.stderr,
        )
        raise SystemExit(130) from None
    print(
        f"\nsweep {sweep.name}: {counts.done} run, {counts.skipped} already finished, {counts.failed} failed; "
        f"{(time.time() - started) / 60:.1f} min wall with {runner.workers} worker(s)"
    )
    if not args.no_report:
        from intentlab.report import main as report_main

        report_main([sweep.name])
    if counts.failed:
        raise SystemExit(1)
