"""Bird's-eye-view drawings of cooperative frames: point clouds, ground truth, predictions, tracks."""
