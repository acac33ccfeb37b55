"""Where packaged files live: the ament share directory when installed, else the source tree."""
from __future__ import annotations

import os
from pathlib import Path

MODEL_FILES = {"sogmp": "sogmp.pt", "sogmp++": "sogmp_pp.pt", "sogmp_nemc": "sogmp_nemc.pt", "sogmp_student": "sogmp_student.pt",
               "convlstm": "convlstm.pt", "phydnet": "phydnet.pt", "deeptracking": "deeptracking.pt"}   # baselines
_SOURCE_ROOT = Path(__file__).resolve().parents[1]


def share_dir() -> Path:
    """share/sogmp_ros of the install space (found through the ament index), else the repository root."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return Path(get_package_share_directory("sogmp_ros"))
        except (PackageNotFoundError, ValueError, LookupError, OSError):
            pass
    except ImportError:
        pass
    return _SOURCE_ROOT


def demo_bag() -> Path | None:
    """The shipped demo bag data/demo_jackal.bag (install space or source tree), or None."""
    return next((p for p in (share_dir() / "data" / "demo_jackal.bag", _SOURCE_ROOT / "data" / "demo_jackal.bag")
                 if p.is_file()), None)


def packaged_model(model_type: str) -> Path:
    """The shipped weights for ``model_type`` (a key of MODEL_FILES); $SOGMP_MODELS_DIR overrides."""
    if model_type not in MODEL_FILES:
        raise ValueError(f"no packaged model for {model_type!r}; choose from {', '.join(MODEL_FILES)}")
    roots = [Path(os.environ["SOGMP_MODELS_DIR"])] if os.environ.get("SOGMP_MODELS_DIR") else []
    roots += [share_dir() / "models", _SOURCE_ROOT / "models"]
    for root in roots:
        if (root / MODEL_FILES[model_type]).is_file():
            return root / MODEL_FILES[model_type]
    return roots[0] / MODEL_FILES[model_type]   # does not exist: load_model names it in its error


def config_file(name: str) -> Path:
    for root in (share_dir() / "config", _SOURCE_ROOT / "config"):
        if (root / name).is_file():
            return root / name
    return _SOURCE_ROOT / "config" / name


def resolve_model_path(name_or_path: str) -> Path:
    """A model file path as given, or a packaged model name (sogmp, sogmp++)."""
    p = Path(name_or_path)
    if not p.exists() and name_or_path in MODEL_FILES:
        return packaged_model(name_or_path)
    return p
