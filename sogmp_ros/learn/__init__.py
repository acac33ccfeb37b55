"""Training (``sogmp train``) and evaluation (``sogmp eval``) over the shared prediction pipeline."""
