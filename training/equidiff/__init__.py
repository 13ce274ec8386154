"""PyTorch twin of the EquiDiff model (see docs/model.md): the training-side implementation that
the C++ engine must match bit for bit in structure and within float tolerance in value."""
