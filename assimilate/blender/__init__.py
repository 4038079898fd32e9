"""The thin Blender layer: armatures, actions and BVH files to and from plain arrays."""
