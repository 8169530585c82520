"""Figures and geometry for evaluation reports (plots of predictions, latent PCA, point-cloud curvature)."""
