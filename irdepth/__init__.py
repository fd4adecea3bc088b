"""irdepth: depth and texture of moving scenes from structured infrared light.

An implementation of Frueh & Zakhor, "Capturing 2½D Depth and Texture of Time-Varying Scenes
Using Structured Infrared Light", with a simulator of the whole rig. The pipeline's stages, one
module each: ``rig`` and ``recording`` (I/O), ``hline``, ``silhouette``, ``vlines`` (IR-frame
features), ``identify`` (V-plane identification and triangulation), ``densify`` (VIS-frame
processing), ``pipeline`` (the streaming driver), ``evaluate`` (metrics against ground truth).
"""
__version__ = "0.1.0"
