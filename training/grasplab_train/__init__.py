"""Training and ONNX export of grasplab's grasp classifiers (SPEC §6)."""
