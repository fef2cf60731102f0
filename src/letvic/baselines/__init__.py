"""Baselines LET-VIC is compared against: tracking-by-detection (PointPillars detector, AB3DMOT tracker).

Each baseline is a sub-package (``letvic.baselines.ab3dmot``, ...); import from the sub-package.
"""
