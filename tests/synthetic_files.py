"""Small synthetic data and prediction files, and the HDF5 edits that break them, shared by the
validator tests (test_validate.py, test_malformed_corpus.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import h5py

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from synthetic import noisy_predict, write_split  # noqa: E402

#: Points per cloud of the synthetic files.
N = 16


def write_synthetic_files(folder: Path) -> dict[str, Path]:
    """Into ``folder``: a labelled data file (two samples per category, N points), its public
    twin and a noisy prediction answering every sample. Keys data, public, pred and dir."""
    data = write_split(folder / "data.h5", per_category=2, n=N)
    public = write_split(folder / "public.h5", per_category=2, n=N, kind="public")
    pred = noisy_predict(data, folder / "pred.h5", skip=-1, nan_every=0)
    return {"data": data, "public": public, "pred": pred, "dir": folder}


def edited_copy(src: Path, dst: Path, edit) -> Path:
    """``src`` copied to ``dst``, then ``edit(h5py.File)`` applied to the copy."""
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "a") as f:
        edit(f)
    return dst


def replace_dataset(f: h5py.File, key: str, value, **kw) -> None:
    """The dataset ``key`` rewritten as ``value`` (``kw`` go to ``create_dataset``)."""
    del f[key]
    f.create_dataset(key, data=value, **kw)
