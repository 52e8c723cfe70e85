//! The 3D hand view (wgpu): see ARCHITECTURE.md.
