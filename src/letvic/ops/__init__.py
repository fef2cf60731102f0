"""Numerically delicate kernels in pure PyTorch (multi-scale deformable attention)."""
