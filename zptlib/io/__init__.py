"""Files in and out: a user's mesh and its frame (``meshio``), rigged glTF / VRM and their compression
(``gltf_rig``, ``gltf_compression``), a rig's bones as our joints and parts (``rig_parts``) and its
clips as a pose source (``rig_motion``), BVH (``bvh``), the data sets (``datasets``), checkpoints
(``checkpoint``) and the exported GLB / frames (``export``). Imports only :mod:`zptlib.core`.
"""
