"""MIMO QFT: uncertain plant matrices, element-wise specs, sequential loop closing with exact
bilinear bounds, and the verification of the whole MIMO loop (``docs/mimo.md``)."""
from .plant import MatrixPlant, MatrixTemplateSet, check_square_matrix

__all__ = ["MatrixPlant", "MatrixTemplateSet", "check_square_matrix"]
