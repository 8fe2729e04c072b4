"""Every validator message, on broken prediction files written here; and ``cartbench validate``."""


import h5py
import numpy as np
import pytest
from synthetic_files import N, edited_copy, write_synthetic_files
from synthetic_files import replace_dataset as _replace

from cartbench.cli.main import main
from cartbench.predictions import validate


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    made = write_synthetic_files(tmp_path_factory.mktemp("v"))
    return made["data"], made["public"], made["pred"]


def _broken(files, tmp_path, edit):
    data, _, pred = files
    return validate(edited_copy(pred, tmp_path / "broken.h5", edit), data)


def _texts(rep):
    return [str(m) for m in rep.messages]


def _has(rep, level, *parts):
    hits = [t for t in _texts(rep) if t.startswith(level) and all(p in t for p in parts)]
    assert hits, f"no {level} with {parts} in {_texts(rep)}"


def _refused(files, tmp_path, edit, field, text):
    """The prediction file broken by ``edit`` is refused with an error naming ``field``."""
    rep = _broken(files, tmp_path, edit)
    assert not rep.ok
    _has(rep, "error", field, text)


def test_valid_file_and_public_data(files):
    data, public, pred = files
    rep = validate(pred, data)
    assert rep.ok and rep.ok_strict and rep.messages == [] and rep.num_samples == 8
    assert validate(pred, public).ok  # inputs suffice


def test_not_a_file_not_hdf5_truncated(files, tmp_path):
    data, _, pred = files
    _has(validate(tmp_path / "none.h5", data), "error", "file", "no such file")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all" * 10)
    _has(validate(junk, data), "error", "expected an HDF5 file")
    cut = tmp_path / "cut.h5"
    cut.write_bytes(pred.read_bytes()[: pred.stat().st_size // 2])
    rep = validate(cut, data)
    assert not rep.ok and rep.errors[0].field == "file"


@pytest.mark.parametrize(
    ("edit", "field", "text"),
    [
        (
            lambda f: f.attrs.__setitem__("format", "other"),
            "format",
            "expected 'cartbench-predictions', got 'other'",
        ),
        (lambda f: f.attrs.__setitem__("format_version", 9), "format_version", "expected 1, got 9"),
        (lambda f: f.attrs.__setitem__("complete", False), "complete", "half-written"),
        (
            lambda f: f.attrs.__delitem__("method"),
            "method",
            "expected the root attribute, got none",
        ),
        (lambda f: f.attrs.__setitem__("num_points", "16"), "num_points", "expected int, got str"),
        (
            lambda f: f.attrs.__setitem__("settings", "{oops"),
            "settings",
            "expected JSON, got invalid JSON",
        ),
        (lambda f: f.attrs.__setitem__("settings", "[1]"), "settings", "expected a JSON object"),
        (
            lambda f: f.attrs.__setitem__("method", " "),
            "method",
            "expected a non-empty method name",
        ),
        (
            lambda f: f.attrs.__setitem__("data_fingerprint", "sha256:00"),
            "data_fingerprint",
            "got sha256:00",
        ),
        (lambda f: f.attrs.__setitem__("num_points", 17), "num_points", "expected 16, got 17"),
        (
            lambda f: f.attrs.__setitem__("num_samples", 3),
            "num_samples",
            "expected 8 (rows of samples/sample_id), got 3",
        ),
    ],
)
def test_attribute_messages(files, tmp_path, edit, field, text):
    _refused(files, tmp_path, edit, field, text)


@pytest.mark.parametrize(
    ("edit", "field", "text"),
    [
        (lambda f: f.__delitem__("parts"), "parts/", "expected the group, got none"),
        (
            lambda f: f.__delitem__("commands/motion"),
            "commands/motion",
            "expected the dataset, got none",
        ),
        (
            lambda f: (f.__delitem__("commands/motion"), f.create_group("commands/motion")),
            "commands/motion",
            "expected a dataset stored in this file, got Group",
        ),
        (
            lambda f: (
                f.__delitem__("commands/motion"),
                f.__setitem__("commands/motion", h5py.ExternalLink("/etc/x.h5", "/m")),
            ),
            "commands/motion",
            "got ExternalLink",
        ),
        (
            lambda f: _replace(f, "samples/point_part", np.zeros((4, N), np.float32)),
            "samples/point_part",
            "expected int16, got dtype float32",
        ),
        (
            lambda f: _replace(f, "samples/point_part", np.zeros((4, N), np.int32)),
            "samples/point_part",
            "expected int16, got int32",
        ),
        (
            lambda f: _replace(f, "samples/sample_id", np.arange(4)),
            "samples/sample_id",
            "expected strings",
        ),
        (
            lambda f: _replace(f, "commands/axis", np.zeros((5, 3), "S4")),
            "commands/axis",
            "expected floats",
        ),
        (
            lambda f: _replace(f, "samples/point_part", np.zeros((4, N + 1), np.int16)),
            "samples/point_part",
            f"expected shape (rows, {N}), got (4, {N + 1})",
        ),
        (
            lambda f: _replace(f, "commands/motion", np.zeros(3)),
            "commands/motion",
            "expected 9 rows like the rest of commands/, got 3",
        ),
        (
            lambda f: (
                f.__delitem__("samples/point_part"),
                f.create_dataset(
                    "samples/point_part", shape=(10**9, N), dtype=np.int16, chunks=(1, N)
                ),
            ),
            "samples/point_part",
            "refused before reading",
        ),
    ],
)
def test_dataset_messages(files, tmp_path, edit, field, text):
    _refused(files, tmp_path, edit, field, text)


def _ids(f):
    return [s.decode() if isinstance(s, bytes) else s for s in f["samples/sample_id"][()]]


def test_coverage_lists_ids(files, tmp_path):
    def edit(f):
        ids = _ids(f)
        ids[1] = "bogus/x/000001"
        ids[2] = ids[0]
        _replace(f, "samples/sample_id", np.array(ids, dtype=object), dtype=h5py.string_dtype())

    rep = _broken(files, tmp_path, edit)
    _has(rep, "error", "bogus/x/000001", "expected an id of the data file")
    _has(rep, "error", "expected each sample once, got rows 0 and 2")
    assert rep.extra_ids == ["bogus/x/000001"] and len(rep.missing_ids) == 2
    for sid in rep.missing_ids:
        _has(rep, "warning", sid, "expected a prediction for this data sample, got none")


def test_label_and_command_messages(files, tmp_path):
    def edit(f):
        pp = f["samples/point_part"][()]
        pp[0, 3] = -2
        f["samples/point_part"][...] = pp
        jt = f["commands/joint_type"][()]
        jt[0] = 5
        f["commands/joint_type"][...] = jt
        k = f["commands/command_index"][()]
        k[1] = 1  # sample row 1 (cabinet, command rows 1-2): index 1 twice
        f["commands/command_index"][...] = k

    rep = _broken(files, tmp_path, edit)
    ids = _ids(h5py.File(files[2], "r"))
    _has(rep, "error", ids[0], "samples/point_part", "expected part ids >= 0 (0 = static), got -2")
    _has(
        rep,
        "error",
        ids[0],
        "commands/joint_type",
        "expected 0 (revolute) or 1 (prismatic) in command 0, got 5",
    )
    _has(rep, "error", ids[1], "commands/command_index", "expected each command_index once")


def test_command_count_index_and_row(files, tmp_path):
    def edit(f):
        k = f["commands/command_index"][()]
        k[2] = 4
        f["commands/command_index"][...] = k
        r = f["commands/sample_row"][()]
        r[-1] = 99
        f["commands/sample_row"][...] = r

    rep = _broken(files, tmp_path, edit)
    _has(rep, "error", "commands/command_index", "expected command_index in 0..1, got 4")
    _has(rep, "error", "commands/sample_row", "expected a row in 0..7, got 99")
    _has(rep, "error", "commands/", "expected 1 command rows (as the data), got 0")


def test_non_finite_values_are_warnings(files, tmp_path):
    def edit(f):
        a = f["commands/axis"][()]
        a[0] = np.nan
        a[1] = 0.0
        f["commands/axis"][...] = a
        jt = f["commands/joint_type"][()]
        jt[2] = 0
        f["commands/joint_type"][...] = jt
        p = f["commands/pivot"][()]
        p[2] = np.nan
        f["commands/pivot"][...] = p
        m = f["commands/motion"][()]
        m[3] = np.inf
        f["commands/motion"][...] = m

    rep = _broken(files, tmp_path, edit)
    assert rep.ok and not rep.ok_strict
    _has(rep, "warning", "commands/axis", "expected a finite axis in command 0")
    _has(
        rep, "warning", "commands/axis", "expected an axis of norm > 1e-09 in command 0, got norm 0"
    )
    _has(rep, "warning", "commands/pivot", "expected a finite pivot for a revolute prediction")
    _has(rep, "warning", "commands/motion", "expected a finite motion", "got inf")
    data, _, _ = files
    strict = validate(tmp_path / "broken.h5", data, strict=True)
    assert not strict.ok and len(strict.errors) == len(rep.messages)


def test_confidence_and_manipulated_messages(files, tmp_path):
    def edit(f):
        _replace(f, "parts/sample_row", np.array([0, 0, 1, 99]), maxshape=(None,))
        _replace(f, "parts/part_id", np.array([11, 11, 0, 1], np.int16), maxshape=(None,))
        _replace(
            f, "parts/confidence", np.array([0.5, np.nan, 1.0, 1.0], np.float32), maxshape=(None,)
        )
        _replace(f, "manipulated/sample_row", np.array([2, 2]), maxshape=(None,))
        _replace(
            f, "manipulated/points", np.full((2, N, 3), np.nan, np.float32), maxshape=(None, N, 3)
        )

    rep = _broken(files, tmp_path, edit)
    _has(rep, "error", "parts/sample_row", "expected a row in 0..7, got 99")
    _has(rep, "error", "parts/part_id", "expected a movable part id >= 1, got 0")
    _has(rep, "error", "parts/confidence", "expected a finite confidence for part 11, got nan")
    _has(rep, "error", "parts/part_id", "expected one confidence per part, got part 11 2 times")
    _has(rep, "error", "manipulated/sample_row", "expected one manipulated cloud per sample")
    _has(rep, "warning", "manipulated/points", "expected a finite manipulated cloud")


def test_many_messages_are_capped(files, tmp_path):
    from cartbench.predictions.validate import MAX_LISTED, ValidationReport

    rep = _broken(files, tmp_path, lambda f: f["commands/motion"].__setitem__(Ellipsis, np.nan))
    assert len(rep.warnings) == 9 and rep.ok  # one per command row, under the cap
    many = ValidationReport(tmp_path / "x", None)
    many.add_many("error", "f", [(str(i), "bad") for i in range(MAX_LISTED + 5)], "bad things")
    assert len(many.messages) == MAX_LISTED + 1
    assert str(many.messages[-1]) == "error: f: ... and 5 more bad things"


def test_cli_exit_codes(files, tmp_path, capsys):
    data, public, pred = files
    assert main(["validate", str(pred), "--data", str(public)]) == 0
    assert "valid (0 errors" in capsys.readouterr().out
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"x" * 100)
    assert main(["validate", str(bad), "--data", str(data)]) == 1
    assert "INVALID" in capsys.readouterr().out
