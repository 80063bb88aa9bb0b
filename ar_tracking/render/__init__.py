"""Reusable rendering cores (numpy + OpenCV, no ROS): z-buffer rasteriser, meshes, textured quads.

- ``render_depth(camera_model, T_camera_object, mesh) -> (depth, face_index)``
- ``render_silhouette(camera_model, T_camera_object, mesh) -> bool mask``
- ``canvas_for(camera_model)``: the pinhole canvas + remap through the distortion
- ``render_planar(canvas, T_camera_target, texture)``: a textured quad layer
"""
from ar_tracking.render.canvas import Canvas, canvas_for
from ar_tracking.render.mesh import front_faces, rasterize_mesh, render_depth, render_silhouette, shade_faces
from ar_tracking.render.planar import Layer, render_planar
from ar_tracking.render.raster import rasterize

__all__ = ['Canvas', 'canvas_for', 'render_depth', 'render_silhouette', 'rasterize_mesh', 'front_faces',
           'shade_faces', 'Layer', 'render_planar', 'rasterize']
