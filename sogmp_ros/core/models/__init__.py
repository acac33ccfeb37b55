"""Networks (SOGMP, SOGMP++, SOGMP_NEMC; the distilled student; the paper's learned baselines ConvLSTM,
PhyDNet, DeepTracking) and their file format."""
from .sogmp import (
    AUTHORS_PARAMETER_COUNTS,
    MODEL_TYPES,
    PAPER_PARAMETER_COUNTS,
    PAPER_PARAMETERS,
    SOGMP,
    ConvLSTMCell,
    ModelConfig,
    kl_divergence,
    loss_fn,
    num_parameters,
)
from .student import STUDENT_TYPES, SOGMPStudent, StudentConfig, stats_from_logits, student_loss
from .baselines import (BASELINE_PARAMETER_COUNTS, BASELINE_TYPES, PAPER_BASELINE_PARAMETER_COUNTS,
                        PAPER_BASELINE_PARAMETERS, RecurrentBaseline, baseline_loss)
from .convlstm import ConvLSTMBaseline, ConvLSTMConfig
from .deeptracking import DeepTrackingBaseline, DeepTrackingConfig
from .phydnet import PhyDNetBaseline, PhyDNetConfig
from .io import FORMAT, ModelLoadError, build_model, load_model, save_model

__all__ = [
    "AUTHORS_PARAMETER_COUNTS", "MODEL_TYPES", "PAPER_PARAMETER_COUNTS", "PAPER_PARAMETERS", "SOGMP", "ConvLSTMCell",
    "ModelConfig", "kl_divergence", "loss_fn", "num_parameters",
    "STUDENT_TYPES", "SOGMPStudent", "StudentConfig", "stats_from_logits", "student_loss",
    "BASELINE_PARAMETER_COUNTS", "BASELINE_TYPES", "PAPER_BASELINE_PARAMETER_COUNTS", "PAPER_BASELINE_PARAMETERS",
    "RecurrentBaseline", "baseline_loss", "ConvLSTMBaseline", "ConvLSTMConfig", "DeepTrackingBaseline",
    "DeepTrackingConfig", "PhyDNetBaseline", "PhyDNetConfig",
    "FORMAT", "ModelLoadError", "build_model", "load_model", "save_model",
]
