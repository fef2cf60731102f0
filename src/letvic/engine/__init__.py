"""Engine: training, inference, checkpoints and distributed execution (torch.distributed / torchrun)."""
