//! The depth camera: pinhole model and poses, depth rendering (GPU kernel and
//! CPU twin), back-projection to world points, and the noisy-depth model.

pub mod back_project;
pub mod camera;
pub mod depth;
pub mod depth_cpu;
pub mod noise;
