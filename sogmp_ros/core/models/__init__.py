"""Networks (SOGMP, SOGMP++, SOGMP_NEMC; the distilled student) and their file format."""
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
from .student import STUDENT_TYPES, SOGMPStudent, StudentConfig, stats_from_logits, student_loss
from .io import FORMAT, ModelLoadError, build_model, load_model, save_model

__all__ = [
    "AUTHORS_PARAMETER_COUNTS", "MODEL_TYPES", "PAPER_PARAMETER_COUNTS", "SOGMP", "ConvLSTMCell",
    "ModelConfig", "kl_divergence", "loss_fn", "num_parameters",
    "STUDENT_TYPES", "SOGMPStudent", "StudentConfig", "stats_from_logits", "student_loss",
    "FORMAT", "ModelLoadError", "build_model", "load_model", "save_model",
]
