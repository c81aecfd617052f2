"""The BiLSTM classifier of the paper: model, safe model files, inference and training (needs torch)."""
