"""Registration baselines of the paper's comparison (Open3D ICP, FGR, RANSAC; :mod:`meshon.baselines.registration`)."""
