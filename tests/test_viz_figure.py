"""``cartbench show``: a Fig. 5-style PNG of one sample; checked for size, non-blankness,
determinism and clear errors (never for its pixels)."""

from __future__ import annotations

import numpy as np
import pytest
from viz_support import reference_predictions

from cartbench.cli.main import main
from cartbench.viz.scene import load_scene


@pytest.fixture(scope="module")
def preds(tiny_split, tmp_path_factory):
    return reference_predictions(tiny_split, tmp_path_factory.mktemp("viz_preds"))


def assert_png_not_blank(path, min_bytes=10_000, max_bytes=300_000):
    from PIL import Image

    size = path.stat().st_size
    assert min_bytes < size < max_bytes, size
    img = np.asarray(Image.open(path).convert("L"), np.float64)
    assert img.shape[0] > 200 and img.shape[1] > 200
    dark = (img < 200).mean()
    assert dark > 0.01, dark  # points, axes and titles cover more than 1 % of the picture
    assert img.std() > 10.0


def test_show_writes_a_figure_with_truth_and_each_prediction(tiny_split, preds, tmp_path,
                                                             capsys):
    out = tmp_path / "fig.png"
    rc = main(["show", str(tiny_split["test"]), "--sample", "0", "--pred",
               str(preds["oracle"]), "--pred", str(preds["noisy-oracle"]), "--out", str(out)])
    assert rc == 0
    assert "3 column(s)" in capsys.readouterr().out
    assert_png_not_blank(out)
    again = tmp_path / "again.png"
    assert main(["show", str(tiny_split["test"]), "--sample", "0", "--pred",
                 str(preds["oracle"]), "--pred", str(preds["noisy-oracle"]), "--out",
                 str(again)]) == 0
    assert again.read_bytes() == out.read_bytes()


def test_scene_layers_hold_the_errors_and_the_manipulated_clouds(tiny_split, preds):
    scene = load_scene(tiny_split["test"], 1, [preds["oracle"], preds["noisy-oracle"]])
    oracle, noisy = scene.predictions
    assert scene.truth is not None and scene.truth.errors is None
    # The oracle answers the truth: no error, and its rebuilt cloud is the true after-state.
    assert oracle.errors["mAP_pct"] == pytest.approx(100.0)
    assert oracle.errors["displacement_D"] == pytest.approx(0.0, abs=1e-6)
    assert np.allclose(oracle.manipulated, scene.truth.manipulated, atol=1e-5)
    assert all(c["axis_deg"] < 1e-3 for c in oracle.errors["commands"])
    assert not np.allclose(scene.truth.manipulated, scene.points)  # something moves
    lines = noisy.error_lines()
    assert lines[0].startswith("mAP ") and " %" in lines[0] and " D" in lines[0]
    assert all("deg" in line for line in lines[1:])


def test_show_errors_name_the_sample_and_the_file(tiny_split, preds, tmp_path, capsys):
    rc = main(["show", str(tiny_split["test"]), "--sample", "no/such/000000", "--out",
               str(tmp_path / "x.png")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "expected --sample to be a sample id of the file" in err and "no/such/000000" in err
    rc = main(["show", str(tiny_split["train"]), "--sample", "0", "--pred",
               str(preds["oracle"]), "--out", str(tmp_path / "x.png")])
    assert rc == 2
    assert "expected predictions for" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
