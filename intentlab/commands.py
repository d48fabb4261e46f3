"""The ``intentlab`` command.

``sweep``, ``data`` and ``report`` are dispatched before Lightning is imported (a report then
takes about 5 s, MLflow's import, instead of 17); every other subcommand (``fit``, ``test``,
``validate``, ``predict``) is :class:`intentlab.cli.IntentlabCLI`'s.

When stderr is not a terminal (a log file, a sweep child, CI) MLflow's artifact download bar is
turned off for the whole command and its children: in a file each redraw is a carriage return on
one endless line. ``MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR`` set by the user is left as it is.
"""

from __future__ import annotations

import os
import sys

DOWNLOAD_BAR = "MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"


def main(argv: list[str] | None = None) -> None:
    """Run ``intentlab ARGV`` (``sys.argv[1:]`` when ``argv`` is None)."""
    from_command_line = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    if not sys.stderr.isatty():
        os.environ.setdefault(DOWNLOAD_BAR, "false")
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
