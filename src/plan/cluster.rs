//! clusters: ball-query clustering of the anomalous points A = {s > τ}. Two
//! points of A closer than `radius_m` belong to the same cluster (connected
//! components, union–find over k-d tree range queries); clusters smaller
//! than `min_points` are dropped.

use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// Clustering settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterConfig {
    /// Anomaly threshold τ.
    pub tau: f32,
    /// Ball-query radius, metres.
    pub radius_m: f32,
    pub min_points: usize,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self {
            tau: 0.5,
            radius_m: 0.15,
            min_points: 15,
        }
    }
}

/// One cluster C_k of anomalous points.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Cluster {
    /// Indices into the scored point set.
    pub members: Vec<usize>,
    /// Centroid a_k, metres.
    pub anchor: Vec3,
    /// Mean anomaly score s̄_k.
    pub mean_score: f32,
    /// Largest distance of a member to the anchor, r_k.
    pub radius_m: f32,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Clusters of {i : scores[i] > τ}, largest first (ties by first member).
pub fn cluster_anomalies(positions: &[Vec3], scores: &[f32], cfg: &ClusterConfig) -> Vec<Cluster> {
    let anomalous: Vec<usize> = (0..positions.len())
        .filter(|&i| scores[i] > cfg.tau)
        .collect();
    if anomalous.is_empty() {
        return Vec::new();
    }
    let arr: Vec<[f32; 3]> = anomalous.iter().map(|&i| positions[i].to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
    let mut parent: Vec<usize> = (0..arr.len()).collect();
    for (a, p) in arr.iter().enumerate() {
        for nb in tree
            .query(p)
            .within::<SquaredEuclidean<f32>>(cfg.radius_m * cfg.radius_m)
            .unsorted()
            .execute()
        {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, nb.item as usize));
            if ra != rb {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<usize>> =
        std::collections::BTreeMap::new();
    for (a, &point) in anomalous.iter().enumerate() {
        let r = find(&mut parent, a);
        groups.entry(r).or_default().push(point);
    }
    let mut out: Vec<Cluster> = groups
        .into_values()
        .filter(|m| m.len() >= cfg.min_points)
        .map(|members| {
            let anchor = members.iter().map(|&i| positions[i]).sum::<Vec3>() / members.len() as f32;
            let mean_score = members.iter().map(|&i| scores[i]).sum::<f32>() / members.len() as f32;
            let radius_m = members
                .iter()
                .map(|&i| positions[i].distance(anchor))
                .fold(0.0, f32::max);
            Cluster {
                members,
                anchor,
                mean_score,
                radius_m,
            }
        })
        .collect();
    out.sort_by(|a, b| {
        b.members
            .len()
            .cmp(&a.members.len())
            .then(a.members[0].cmp(&b.members[0]))
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separated_blobs_become_separate_clusters() {
        let mut pts = Vec::new();
        for i in 0..30 {
            pts.push(Vec3::new(0.01 * i as f32, 0.0, 0.0));
            pts.push(Vec3::new(5.0 + 0.01 * i as f32, 0.0, 0.0));
        }
        pts.push(Vec3::new(10.0, 0.0, 0.0)); // lone anomalous point: too small
        let mut scores = vec![0.9; pts.len()];
        scores[0] = 0.1; // below τ
        let c = cluster_anomalies(
            &pts,
            &scores,
            &ClusterConfig {
                tau: 0.5,
                radius_m: 0.05,
                min_points: 5,
            },
        );
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].members.len(), 30);
        assert_eq!(c[1].members.len(), 29);
        assert!(c.iter().all(|k| k.mean_score > 0.89));
    }
}
