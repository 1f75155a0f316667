"""Flow-guided motion predictor (Asghar et al.) trained on dogm-flow stores."""
