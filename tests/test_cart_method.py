"""The registered "cart" / "cart-no-ttsa" predictors through `cartbench train` and `predict`."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from cartbench.cli.main import main
from cartbench.errors import CartbenchError
from cartbench.predictions import open_predictions
from cartbench.predictor import create, get_method

QUICK = json.dumps({"seg_train.steps": 6, "art_train.steps": 6})


@pytest.fixture(scope="module")
def trained(tiny_split, tmp_path_factory):
    out = tmp_path_factory.mktemp("cart_run") / "run"
    rc = main(["train", "--method", "cart", "--data", str(tiny_split["train"]), "--out", str(out),
               "--set", "recipe=tiny", "--set", f"overrides={QUICK}", "--no-progress"])
    assert rc == 0
    return out


def test_registry_metadata_matches_the_classes():
    assert get_method("cart").trainable and get_method("cart-no-ttsa").trainable
    assert create("cart-no-ttsa").config["ttsa"] is False
    assert create("cart").config["ttsa"] is True


def test_train_writes_a_checkpoint_with_config_K_and_fingerprint(trained, tiny_split):
    from baselines.cart.checkpoint import load_cart
    from cartbench.data import open_split

    meta = json.loads((trained / "final" / "meta.json").read_text())
    assert meta["method"] == "cart" and meta["K"] == 3
    model, wmeta = load_cart(trained / "final" / "state" / "cart.pt")
    with open_split(tiny_split["train"]) as f:
        assert meta["train_fingerprint"] == f.info.fingerprint
        assert meta["track"] == f.info.track == "canonical"
    assert wmeta["config"]["recipe"] == "tiny" and wmeta["config"]["seg_train"]["steps"] == 6
    assert wmeta["train_log"]["artnet"]["steps"] == 6
    # The Seg-Net-stage checkpoint is there for --resume.
    assert (trained / "checkpoints" / "step-00000006" / "meta.json").is_file()
    log = (trained / "log.csv").read_text().splitlines()
    assert log[0].startswith("step,epoch,art_motion") and len(log) >= 3


def test_training_longer_than_the_budget_warns_and_changes_nothing():
    import warnings

    from baselines.cart.config import recipe
    from baselines.cart.method import TrainingTimeWarning, warn_if_slow

    cfg = recipe("tiny").with_overrides({"warn_minutes": 1.0})
    log = {"segnet": {"seconds": 40.0}, "artnet": {"seconds": 30.0}, "mask_seconds": 1.0}
    with pytest.warns(TrainingTimeWarning, match=r"took 1\.2 min, more than the 'tiny' "
                                                  r"recipe's budget of 1 min"):
        warn_if_slow(cfg, log)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_slow(cfg.with_overrides({"warn_minutes": 2.0}), log)
        warn_if_slow(cfg.with_overrides({"warn_minutes": 0.0}), log)  # 0: never


def test_predict_with_and_without_ttsa(trained, tiny_split, tmp_path):
    data = tiny_split["test_public"]
    motions = {}
    for name, extra in (("cart", []), ("cart-no-ttsa-via-set", ["--set", "ttsa=false"])):
        out = tmp_path / f"{name}.h5"
        rc = main(["predict", "--method", "cart", "--data", str(data), "--out", str(out),
                   "--checkpoint", str(trained), "--no-progress", *extra])
        assert rc == 0
        with open_predictions(out) as p:
            assert p.info.num_samples == 4
            assert p.point_part(np.arange(4)).shape == (4, 1024)
            cmds = p.table("commands")
            assert len(cmds["motion"]) == 4 and np.isfinite(cmds["motion"]).all()
            assert np.allclose(np.linalg.norm(cmds["axis"], axis=1), 1.0, atol=1e-5)
            motions[name] = cmds["motion"]
    # TTSA changes the motion of at least one command and nothing else in the answers.
    assert not np.array_equal(motions["cart"], motions["cart-no-ttsa-via-set"])
    rc = main(["evaluate", str(tmp_path / "cart.h5"), "--data", str(tiny_split["test_private"])])
    assert rc == 0


def test_cart_no_ttsa_runs_on_a_cart_checkpoint_without_ttsa(trained, tiny_split, tmp_path):
    data = tiny_split["test_public"]
    outs = {}
    for method, extra in (("cart-no-ttsa", []), ("cart", ["--set", "ttsa=false"])):
        out = outs[method] = tmp_path / f"{method}.h5"
        rc = main(["predict", "--method", method, "--data", str(data), "--out", str(out),
                   "--checkpoint", str(trained), "--no-progress", *extra])
        assert rc == 0
    with open_predictions(outs["cart-no-ttsa"]) as a, open_predictions(outs["cart"]) as b:
        assert a.info.method == "cart-no-ttsa"
        # The checkpoint's ttsa = True does not override the ablation's own default.
        assert json.loads(json.dumps(a.info.settings))["config"]["ttsa"] is False
        np.testing.assert_array_equal(a.table("commands")["motion"], b.table("commands")["motion"])
    # Another method still refuses a Cart checkpoint.
    with pytest.raises(CartbenchError, match="a checkpoint of method 'cart'"):
        from cartbench.harness import predict

        predict("state-difference", data, tmp_path / "x.h5", checkpoint=trained)


def test_resume_after_the_segnet_stage_skips_it_and_keeps_its_logs(tmp_path, tiny_split):
    from baselines.cart.checkpoint import load_cart

    args = ["train", "--method", "cart", "--data", str(tiny_split["train"]), "--set",
            "recipe=tiny", "--set", f"overrides={QUICK}", "--no-progress"]
    whole = tmp_path / "whole"
    assert main([*args, "--out", str(whole)]) == 0
    whole_model, whole_meta = load_cart(whole / "final" / "state" / "cart.pt")
    run = tmp_path / "run"
    shutil.copytree(whole, run)
    shutil.rmtree(run / "final")
    shutil.rmtree(run / "progress")
    (run / "checkpoints" / "latest.json").write_text(json.dumps({"name": "step-00000006"}))
    assert main([*args, "--out", str(run), "--resume"]) == 0
    model, meta = load_cart(run / "final" / "state" / "cart.pt")
    log, whole_log = meta["train_log"], whole_meta["train_log"]
    assert log["segnet"].get("resumed") is True
    assert log["segnet"]["steps"] == whole_log["segnet"]["steps"] == 6
    assert "resumed" not in whole_log["segnet"]
    # Art-Net trained again from its start, on the same Seg-Net: the same weights.
    for k, v in whole_model.artnet.state_dict().items():
        assert torch.equal(v, model.artnet.state_dict()[k]), k


def test_a_device_move_keeps_the_trained_weights(trained):
    method = get_method("cart")()
    method.load(trained / "final" / "state")
    before = {k: v.clone() for k, v in method.model.artnet.state_dict().items()}
    method.model.device = "another device"  # as a model loaded for another device would be
    moved = method._ready_model()
    assert moved.device == method.device and not moved.artnet.training
    assert all(torch.equal(before[k], v) for k, v in moved.artnet.state_dict().items())


def test_state_difference_shares_carts_segnet_and_refuses_another_recipes(trained, tiny_split,
                                                                          tmp_path):
    import torch

    from baselines.cart.checkpoint import load_cart
    from baselines.cart.config import recipe
    from baselines.state_difference.segstage import load_segnet_weights
    from cartbench.harness import train

    cfg = {"recipe": "tiny", "seg_steps": 15, "head_steps": 3, "num_threads": 1,
           "segnet_from": str(trained)}
    r = train("state-difference", tiny_split["train"], None, tmp_path / "sd", config=cfg,
              progress=False)
    sd = torch.load(r.final.state_dir / "weights.pt", weights_only=True)["segnet"]
    cart, _ = load_cart(trained / "final" / "state" / "cart.pt")
    for k, v in cart.segnet.state_dict().items():
        assert torch.equal(v, sd[k]), k
    with pytest.raises(CartbenchError, match="expected a Seg-Net trained with"):
        load_segnet_weights(trained, recipe("default").segnet)


def test_predict_time_overrides_change_inference_settings_only(trained, tiny_split, tmp_path):
    from cartbench.harness import predict

    labels = {}
    for radius in (0.005, 0.5):
        out = tmp_path / f"r{radius}.h5"
        res = predict("cart-no-ttsa", tiny_split["test_public"], out, checkpoint=trained,
                      config={"overrides": {"cluster.radius": radius}}, progress=False)
        assert res is not None
        with open_predictions(out) as p:
            assert p.info.settings["config"]["overrides"] == {"cluster.radius": radius}
            labels[radius] = p.point_part(np.arange(4))
    # A huge radius links every movable point into one cluster; a tiny one leaves clusters
    # under min_points (16), which drop to static: fewer points carry a part label.
    assert (labels[0.005] > 0).sum() < (labels[0.5] > 0).sum()
    assert (labels[0.5].max(axis=1) <= 1).all()
    with pytest.raises(CartbenchError,
                       match=r"only cluster\.\*, ttsa\.\* settings can change"):
        predict("cart-no-ttsa", tiny_split["test_public"], tmp_path / "bad.h5",
                checkpoint=trained, config={"overrides": {"artnet.head_width": 7}},
                progress=False)
