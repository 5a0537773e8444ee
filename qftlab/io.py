"""Reading and writing the workbook's data files, atomically.

Every file in ``data/`` is written through this module: the content goes to a temporary file
in the same folder first and replaces the target only once it is complete, so an interrupted
run never leaves a half-written file behind.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "REPO_ROOT",
    "DATA_DIR",
    "FIGURES_DIR",
    "data_path",
    "exists",
    "write_csv",
    "write_json",
    "read_csv",
    "read_json",
    "atomic_write_bytes",
]

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA_DIR = Path(os.environ.get("QFTLAB_DATA_DIR", REPO_ROOT / "data"))
FIGURES_DIR = Path(os.environ.get("QFTLAB_FIGURES_DIR", REPO_ROOT / "figures"))


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not name:
        raise TypeError(f"name must be a non-empty file name string, got {name!r}")
    if Path(name).name != name:
        raise ValueError(
            f"name must be a bare file name inside data/, got {name!r}; drop the folder"
        )
    return name


def data_path(name: str) -> Path:
    """Path of the file ``name`` inside the data folder."""
    return DATA_DIR / _check_name(name)


def exists(name: str) -> bool:
    """Whether ``data/name`` exists."""
    return data_path(name).is_file()


def atomic_write_bytes(path: Path, payload: bytes) -> Path:
    """Write ``payload`` to ``path`` through a temporary file and ``os.replace``.

    Parameters
    ----------
    path : pathlib.Path
        Target file; its folder is created if needed.
    payload : bytes
        Complete file content.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or pathlib.Path, got {type(path).__name__}")
    if not isinstance(payload, (bytes, bytearray)):
        raise TypeError(f"payload must be bytes, got {type(payload).__name__}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_csv(df: pd.DataFrame, name: str) -> Path:
    """Write a DataFrame to ``data/name`` as CSV (no index), atomically.

    Floats are written with ``repr`` precision, so the same numbers give the same bytes.
    """
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"df must be a pandas DataFrame, got {type(df).__name__}")
    text = df.to_csv(index=False, lineterminator="\n")
    return atomic_write_bytes(data_path(name), text.encode("utf-8"))


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return obj.as_posix()
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def write_json(obj, name: str) -> Path:
    """Write ``obj`` to ``data/name`` as indented, key-sorted JSON, atomically.

    numpy scalars and arrays are converted to plain numbers and lists.
    """
    text = json.dumps(obj, indent=2, sort_keys=True, default=_json_default, allow_nan=True)
    return atomic_write_bytes(data_path(name), (text + "\n").encode("utf-8"))


def read_csv(name: str) -> pd.DataFrame:
    """Read ``data/name`` as a DataFrame.

    Raises
    ------
    TypeError, ValueError
        ``name`` not a bare file name.
    FileNotFoundError
        The file does not exist yet (its notebook has not run).
    """
    path = data_path(name)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist; run the notebook that writes {name} first")
    return pd.read_csv(path)


def read_json(name: str) -> dict:
    """Read ``data/name`` as JSON.

    Raises
    ------
    TypeError, ValueError
        ``name`` not a bare file name.
    FileNotFoundError
        The file does not exist yet (its notebook has not run).
    """
    path = data_path(name)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist; run the notebook that writes {name} first")
    return json.loads(path.read_text(encoding="utf-8"))
