//! The depth camera as the robot knows it: the pinhole model and poses, depth
//! frames, and back-projection of a frame to world-frame ray ends (GPU kernel
//! and CPU twin). Rendering frames and corrupting them with noise are the
//! simulator's (`sim`), so everything here works on real sensor data too.

pub mod back_project;
pub mod camera;
pub mod depth;
