//! Bidirectional Chamfer loss for training: for each predicted point its
//! nearest target point and vice versa (found on the CPU with a k-d tree,
//! without gradient), then the mean squared distances between the matched
//! pairs, differentiated through the prediction. Per chunk, in f32.

use burn::prelude::*;
use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// Nearest neighbour index in `to` of every point of `from`.
pub fn nearest_indices(from: &[Vec3], to: &[Vec3]) -> Vec<u32> {
    let pts: Vec<[f32; 3]> = to.iter().map(|p| p.to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&pts).expect("non-empty target");
    from.iter()
        .map(|p| {
            tree.query(&p.to_array())
                .nearest_one::<SquaredEuclidean<f32>>()
                .execute()
                .item
        })
        .collect()
}

fn to_vec3(t: &Tensor<2>) -> Vec<Vec3> {
    let data: Vec<f32> = t
        .to_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 tensor");
    data.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

fn index_tensor(v: &[u32], device: &Device) -> Tensor<1, Int> {
    let data: Vec<i32> = v.iter().map(|&i| i as i32).collect();
    Tensor::<1, Int>::from_data(TensorData::new(data, [v.len()]), device)
}

/// Chamfer loss between `pred: [N, 3]` (differentiable) and `target: [G, 3]`:
/// mean_i |p_i − t_nn(i)|² + mean_j |t_j − p_nn(j)|², a scalar tensor.
pub fn chamfer_loss(pred: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let device = pred.device();
    let (p, t) = (to_vec3(&pred), to_vec3(&target));
    let p2t = index_tensor(&nearest_indices(&p, &t), &device);
    let t2p = index_tensor(&nearest_indices(&t, &p), &device);
    let a = (pred.clone() - target.clone().select(0, p2t))
        .powi_scalar(2)
        .sum_dim(1)
        .mean();
    let b = (target - pred.select(0, t2p))
        .powi_scalar(2)
        .sum_dim(1)
        .mean();
    a + b
}

/// The same quantity by brute force on the CPU (reference for tests).
pub fn chamfer_brute_force(pred: &[Vec3], target: &[Vec3]) -> f64 {
    let nn = |a: &Vec3, set: &[Vec3]| {
        set.iter()
            .map(|b| a.distance_squared(*b) as f64)
            .fold(f64::INFINITY, f64::min)
    };
    let x: f64 = pred.iter().map(|p| nn(p, target)).sum::<f64>() / pred.len() as f64;
    let y: f64 = target.iter().map(|t| nn(t, pred)).sum::<f64>() / target.len() as f64;
    x + y
}
