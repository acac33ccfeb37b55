"""Networks (SOGMP, SOGMP++, SOGMP_NEMC) and their file format."""
from .sogmp import (
    AUTHORS_PARAMETER_COUNTS,
    MODEL_TYPES,
    PAPER_PARAMETER_COUNTS,
    SOGMP,
    ConvLSTMCell,
    ModelConfig,
    kl_divergence,
    loss_fn,
    num_parameters,
)
from .io import FORMAT, ModelLoadError, load_model, save_model

__all__ = [
    "AUTHORS_PARAMETER_COUNTS", "MODEL_TYPES", "PAPER_PARAMETER_COUNTS", "SOGMP", "ConvLSTMCell",
    "ModelConfig", "kl_divergence", "loss_fn", "num_parameters",
    "FORMAT", "ModelLoadError", "load_model", "save_model",
]
