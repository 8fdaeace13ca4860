"""Learned dense features for the tracker: a small U-Net trained on renders of YCB objects.

`model` (the network), `data` (renders and their randomised "realistic" counterparts), `loss` (the dense
correspondence objective), `train` (the seeded training run behind `make features`), `export` (ONNX and the
reference fixture the Rust tests compare against).
"""
