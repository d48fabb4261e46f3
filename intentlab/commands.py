"""The ``intentlab`` command.

``sweep``, ``data`` and ``report`` are dispatched before Lightning is imported (a report then
takes about 5 s, MLflow's import, instead of 17); every other subcommand (``fit``, ``test``,
``validate``, ``predict``) is :class:`intentlab.cli.IntentlabCLI`'s.
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> None:
    """Run ``intentlab ARGV`` (``sys.argv[1:]`` when ``argv`` is None)."""
    from_command_line = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "sweep":
        from intentlab.sweep import main as sweep_main

        sweep_main(argv[1:])
    elif argv and argv[0] == "data":
        from intentlab.data import main as data_main

        data_main(argv[1:])
    elif argv and argv[0] == "report":
        from intentlab.report import main as report_main

        report_main(argv[1:])
    else:
        from intentlab.cli import IntentlabCLI

        IntentlabCLI(args=None if from_command_line else argv)


if __name__ == "__main__":
    main()
