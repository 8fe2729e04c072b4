"""The Predictor base class: definition-time checks, settings, the registry."""

from __future__ import annotations

import numpy as np
import pytest

from cartbench.errors import CartbenchError
from cartbench.predictor import (
    InputSample,
    Predictor,
    PredictorDefinitionError,
    SamplePredictionOut,
    available_methods,
    create,
    get_method,
    parse_settings,
)


def _answer(sample):
    return SamplePredictionOut(np.zeros(sample.num_points, np.int16), [])


def test_complete_subclass_is_registered_and_listed():
    class Complete(Predictor):
        name = "test-complete"
        summary = "a complete test method"
        input_kind = "pair"

        def predict(self, sample):
            return _answer(sample)

    assert get_method("test-complete") is Complete
    listed = {m.name: m for m in available_methods()}
    assert listed["test-complete"].input_kind == "pair"
    assert listed["test-complete"].summary == "a complete test method"


@pytest.mark.parametrize("missing", ["name", "summary", "input_kind"])
def test_missing_class_attribute_fails_at_definition(missing):
    attrs = {"name": f"test-missing-{missing}", "summary": "s", "input_kind": "single",
             "predict": lambda self, s: _answer(s)}
    del attrs[missing]
    with pytest.raises(PredictorDefinitionError, match=missing):
        type("Incomplete", (Predictor,), attrs)
    assert issubclass(PredictorDefinitionError, TypeError)


def test_invalid_input_kind_fails_at_definition():
    with pytest.raises(PredictorDefinitionError, match="input_kind in"):
        class Bad(Predictor):
            name = "test-bad-kind"
            summary = "s"
            input_kind = "triple"

            def predict(self, sample):
                return _answer(sample)


def test_no_predict_fails_at_definition():
    with pytest.raises(PredictorDefinitionError, match="predict"):
        class NoPredict(Predictor):
            name = "test-no-predict"
            summary = "s"
            input_kind = "single"


def test_predict_batch_alone_is_enough():
    class Batched(Predictor, register=False):
        name = "test-batched"
        summary = "s"
        input_kind = "single"

        def predict_batch(self, samples):
            return [_answer(s) for s in samples]

    s = InputSample("a/b/000000", "cabinet", np.zeros((4, 3), np.float32), (), 3, 0, 0)
    assert Batched().predict_batch([s])[0].point_part.shape == (4,)


def test_trainable_without_hooks_fails_at_definition():
    with pytest.raises(PredictorDefinitionError, match="fit, save, load"):
        class Learner(Predictor):
            name = "test-learner"
            summary = "s"
            input_kind = "single"
            trainable = True

            def predict(self, sample):
                return _answer(sample)


def test_name_clash_with_a_builtin_fails():
    with pytest.raises(PredictorDefinitionError, match="built-in"):
        class Fake(Predictor):
            name = "geometric"
            summary = "s"
            input_kind = "single"

            def predict(self, sample):
                return _answer(sample)


def test_unknown_setting_and_unknown_method():
    with pytest.raises(CartbenchError, match="unknown setting.*bogus.*known: .*tilt_deg"):
        create("noisy-oracle", {"bogus": 1})
    with pytest.raises(CartbenchError, match="unknown method 'nope'; known methods: oracle"):
        get_method("nope")
    m = create("noisy-oracle", {"tilt_deg": 2})
    assert m.settings()["tilt_deg"] == 2 and m.settings()["label_flip"] == 0.05


def test_builtin_table_matches_the_classes():
    from cartbench.methods import BUILTIN_METHODS

    assert list(BUILTIN_METHODS)[:3] == ["oracle", "noisy-oracle", "geometric"]
    for name, info in BUILTIN_METHODS.items():
        cls = get_method(name)
        assert (cls.name, cls.input_kind, cls.summary) == (name, info.input_kind, info.summary)
        assert cls.needs_labels == info.needs_labels and cls.trainable == info.trainable


def test_parse_settings():
    assert parse_settings(["a=1", "b=0.5", "c=x", 'd="y"', "e=[1,2]"]) == {
        "a": 1, "b": 0.5, "c": "x", "d": "y", "e": [1, 2]}
    with pytest.raises(CartbenchError, match="KEY=VALUE"):
        parse_settings(["novalue"])


def test_sample_rng_depends_on_seed_and_row_only():
    a = InputSample("x", "cabinet", np.zeros((2, 3)), (), 3, row=5, seed=7)
    b = InputSample("y", "oven", np.ones((2, 3)), (), 5, row=5, seed=7)
    c = InputSample("x", "cabinet", np.zeros((2, 3)), (), 3, row=6, seed=7)
    assert a.rng().random() == b.rng().random() != c.rng().random()


def test_name_clash_with_another_registered_method_fails():
    class First(Predictor):
        name = "test-taken"
        summary = "s"
        input_kind = "single"

        def predict(self, sample):
            return _answer(sample)

    with pytest.raises(PredictorDefinitionError, match="already taken"):
        class Second(Predictor):
            name = "test-taken"
            summary = "s"
            input_kind = "single"

            def predict(self, sample):
                return _answer(sample)
