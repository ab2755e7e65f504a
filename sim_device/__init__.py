"""The emulated pan-tilt laser head: speaks the wire protocol and ray-casts a mesh."""
