"""syfis: build SyFiS (VLN-Trans) on R2R / Matterport3D navigation graphs and train its models."""

__version__ = "0.1.0"
