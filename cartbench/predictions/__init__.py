"""The prediction file format (``cartbench-predictions/1``): writer, reader and validator.

Field-by-field contract: ``cartbench/predictions/README.md``.
"""

from cartbench.predictions.reader import (
    PredictionFile,
    PredictionInfo,
    SamplePrediction,
    open_predictions,
)
from cartbench.predictions.schema import FORMAT_NAME, FORMAT_VERSION
from cartbench.predictions.validate import (
    DataInputs,
    ValidationMessage,
    ValidationReport,
    validate,
    validate_against,
)
from cartbench.predictions.writer import (
    CheckedSample,
    CommandPrediction,
    PredictionWriter,
    check_sample,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "CheckedSample",
    "CommandPrediction",
    "DataInputs",
    "PredictionFile",
    "PredictionInfo",
    "PredictionWriter",
    "SamplePrediction",
    "ValidationMessage",
    "ValidationReport",
    "check_sample",
    "open_predictions",
    "validate",
    "validate_against",
]
