"""dogm-flow pipeline: nuScenes LiDAR -> DOGMs -> allo-centric ground truth -> zarr stores."""

__version__ = "0.1.0"
