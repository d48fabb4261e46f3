"""Checks on the ``--config`` files of a command line, before jsonargparse merges them.

jsonargparse reports a YAML syntax error with a line and column but not the file, and a variant
file given without its base (``ids.yaml`` alone) as ``Option 'objective' is not accepted`` on
``lightning.LightningModule``. :func:`config_file_problem` says which file and what to do:

* the file does not parse as YAML: its name, the line and column, the parser's problem;
* the file is not a mapping of options;
* it sets ``model`` (or ``data``) options without a ``class_path`` while no earlier config file or
  option chose the class: it is a variant, and its base (``base.yaml`` beside it, if there is
  one) must come first.
"""

from __future__ import annotations

from pathlib import Path

import yaml

CLASS_SECTIONS = ("model", "data")


def config_arguments(argv: list[str]) -> list[tuple[str, str]]:
    """``(kind, value)`` in command-line order: ``("config", path)`` for each ``--config``, and
    ``("class", section)`` where an option chooses a section's class (``--model X``,
    ``--model.class_path X``, ``--data=...``)."""
    found: list[tuple[str, str]] = []
    for i, arg in enumerate(argv):
        name, has_value, value = arg.partition("=")
        if name == "--config":
            value = value if has_value else (argv[i + 1] if i + 1 < len(argv) else "")
            found.append(("config", value))
        for section in CLASS_SECTIONS:
            if name in (f"--{section}", f"--{section}.class_path"):
                found.append(("class", section))
    return found


def config_file_problem(argv: list[str]) -> str | None:
    """What is wrong with the ``--config`` files of ``argv`` (see module doc), or None."""
    chosen: set[str] = set()
    for kind, value in config_arguments(argv):
        if kind == "class":
            chosen.add(value)
            continue
        path = Path(value)
        if not path.is_file():
            continue  # jsonargparse names a missing file itself
        try:
            content = yaml.safe_load(path.read_text())
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = (
                f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            )
            problem = getattr(err, "problem", None) or str(err).splitlines()[0]
            return f"config file {path}: not valid YAML{where}: {problem}"
        if content is None:
            continue
        if not isinstance(content, dict):
            return f"config file {path}: expected a mapping of options (key: value), found a {type(content).__name__}"
        for section in CLASS_SECTIONS:
            options = content.get(section)
            if not isinstance(options, dict) or not options:
                continue
            if "class_path" in options:
                chosen.add(section)
            elif section not in chosen:
                keys = sorted(
                    (options.get("init_args") or {})
                    if isinstance(options.get("init_args"), dict)
                    else options
                )
                base = path.parent / "base.yaml"
                example = (
                    f" (here: --config {base} --config {path})"
                    if base.is_file() and base != path
                    else ""
                )
                return (
                    f"config file {path} sets {section} options ({', '.join(map(str, keys[:4]))}) but no "
                    f"{section}.class_path, and no config before it chose the {section} class: it is a variant "
                    f"of a base config, which must come first{example}"
                )
    return None
