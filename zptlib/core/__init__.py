"""The core: facts every layer shares, pure numpy / torch.

The canonical frame (``frame``), the skeletons and the parts table (``skeleton``), linear blend
skinning and forward kinematics (``lbs``), rotations from joint positions (``kinematics``),
meshes (``mesh``), surface and occupancy samples (``sampling``), the rigged-character container
(``character``) and posing it (``pose``), the average human and the average quadruped (``body``,
``quadruped``), the presets (``presets``) and worker pools (``parallel``). Imports nothing above it.
"""
