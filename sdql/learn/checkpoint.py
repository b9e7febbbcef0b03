"""The one reader and writer of the checkpoint format.

A checkpoint is one ``.npz``: a JSON ``meta`` entry (format version, the sdql version
that wrote it, the learner's class and its hyper-parameters) beside the learned
arrays. A checkpoint describes itself: :func:`load` rebuilds the learner it holds,
whatever its class, plant and task, including ones defined outside sdql (named by
import path, ``package.module:Class``).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sdql import _io
from sdql.tasks.kinds import import_object

#: Version of the checkpoint layout; a different one is refused on load.
FORMAT_VERSION = 2

#: Arrays every checkpoint of this version holds (learners may add their own).
LAYOUT = (
    "q_table",
    "v_sample_time",
    "sample_time_visits",
    "rng_state",
    "counters",
    "wall_time_s",
    "curve_sample_time_index",
    "curve_average_reward",
    "curve_steps",
    "curve_outcome",
)


# Checkpoints written before classes were named by import path give a bare class name:
# a built-in plant or task (see sdql.tasks.kinds), or the only learner they knew.
def _legacy_names() -> dict[str, str]:
    from sdql.tasks.kinds import class_names

    return {**class_names(), "SDQL": "sdql.learn.sdql:SDQL"}


def class_path(cls: type) -> str:
    """``module:QualName`` of a class, the name a checkpoint stores.

    A class of a script run as ``python script.py`` lives in ``__main__``, a name no
    other process can import: it is stored under the script's own module name, which
    imports wherever the script's folder is on ``sys.path``.
    """
    module = cls.__module__
    if module == "__main__":
        main = sys.modules["__main__"]
        spec = getattr(main, "__spec__", None)
        if spec is not None and spec.name:
            module = spec.name
        elif getattr(main, "__file__", None):
            module = Path(str(main.__file__)).stem
    return f"{module}:{cls.__qualname__}"


def import_class(path: str, what: str) -> Any:
    """The class named ``module:QualName`` (or a legacy bare name); ValueError if missing."""
    if ":" not in path:
        path = _legacy_names().get(path, path)
    return import_object(path, what)


def dataclass_to_dict(obj: Any) -> dict[str, Any]:
    """A plant or task dataclass as JSON: its import path and its init fields."""
    fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}
    return {
        "type": class_path(type(obj)),
        "fields": {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()},
    }


def dataclass_from_dict(data: dict[str, Any]) -> Any:
    """Rebuild what :func:`dataclass_to_dict` wrote."""
    cls = import_class(data["type"], "plant or task class")
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in data["fields"].items()}
    return cls(**fields)


def write(path: str | Path, learner: Any) -> None:
    """Save ``learner`` (its class, hyper-parameters and learned arrays), atomically."""
    from sdql._version import __version__

    meta = {
        "format_version": FORMAT_VERSION,
        "sdql_version": __version__,
        "learner": class_path(type(learner)),
        "params": learner.get_params(),
    }
    _io.atomic_savez(path, meta=np.array(json.dumps(meta)), **learner.state_arrays())


def read(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and metadata of a checkpoint; ``ValueError`` if unreadable or incompatible.

    Every refusal is one line naming the file and what was expected: a readable ``.npz``
    with a JSON ``meta`` object, ``format_version`` equal to :data:`FORMAT_VERSION` and
    every array of :data:`LAYOUT` and of the learner class (a KeyError deep in a resume
    would name neither).
    """
    from sdql._version import __version__

    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as error:  # OSError, ValueError, EOFError, zipfile.BadZipFile, ...
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(
            f"checkpoint {path} is unreadable or truncated ({reason}); "
            "expected an .npz written by sdql train"
        ) from None
    if "meta" not in arrays:
        raise ValueError(f"checkpoint {path} has no meta entry; it was not written by sdql")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except ValueError:
        meta = None
    if not isinstance(meta, dict):
        raise ValueError(f"checkpoint {path} has a corrupt meta entry; expected a JSON object")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        written = f" (written by sdql {meta['sdql_version']})" if "sdql_version" in meta else ""
        found = "no format version" if version is None else f"format version {version!r}"
        raise ValueError(
            f"checkpoint {path} has {found}{written}; sdql {__version__} "
            f"reads only format version {FORMAT_VERSION}: train the run again, or use the "
            "sdql that wrote it"
        )
    learner = import_class(meta.get("learner", "SDQL"), f"checkpoint {path}: learner class")
    layout = getattr(learner, "_layout", LAYOUT)  # a learner without a table has its own
    required = (*layout, *getattr(learner, "_extra_state", ()))
    missing = [name for name in required if name not in arrays]
    if missing:
        raise ValueError(
            f"checkpoint {path} lacks {', '.join(missing)}; it is not a complete "
            f"format-{FORMAT_VERSION} sdql checkpoint"
        )
    return arrays, meta


def load(path: str | Path, **context: Any) -> Any:
    """The learner a checkpoint holds, with its learned state.

    ``context`` passes what the checkpoint cannot hold to the learner's ``from_params``
    (a Gymnasium learner's ``env``).
    """
    arrays, meta = read(path)
    cls = import_class(meta.get("learner", "SDQL"), "learner class")
    try:
        learner = cls.from_params(meta["params"], **context)
    except (KeyError, TypeError) as error:
        raise ValueError(
            f"checkpoint {path} has parameters this sdql cannot use ({error})"
        ) from None
    learner.set_state_arrays(arrays)
    return learner
