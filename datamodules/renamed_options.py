"""Options renamed for one vocabulary across the DataModules (README, "Conventions"): the old name
still works for this release, with a DeprecationWarning that names the new one.

    cache_dir        where generated data is cached (was ``data_dir`` in the goal, reach and
                     video modules)
    highd_dir        a HighD release's ``data/`` folder (was the traffic module's ``data_dir``)
    towel_pick_file  a real video file in the towel_pick layout (was ``h5_path``)
"""

from __future__ import annotations

import warnings
from typing import Any


def renamed_option(old: str, old_value: Any, new: str, new_value: Any, default: Any) -> Any:
    """The value of option ``new``, taking ``old``'s where only the old name was set.

    Args:
        old: the option's former name (``data.init_args.data_dir``).
        old_value: what was passed under it (None: not set).
        new: the current name.
        new_value: what was passed under the current name.
        default: the current option's default, to tell "not set" from "set".

    Raises:
        ValueError: both names set to different values.
    """
    if old_value is None:
        return new_value
    if new_value != default and new_value != old_value:
        raise ValueError(
            f"{old} is the old name of {new}; set only {new} (got {old}={old_value!r} and "
            f"{new}={new_value!r})"
        )
    warnings.warn(
        f"{old} is deprecated: it is now {new}; the old name works for this release",
        DeprecationWarning,
        stacklevel=3,
    )
    return old_value
