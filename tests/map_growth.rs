//! Table growth of the GPU map (issue 11): tables grow only when their load
//! passes `max_load`, never because probe sequences ran out at a lower load;
//! free-space ray ends never occupy P̃; and the map stays equal to its CPU
//! twin through it all. Key sets: random and clustered, near and far from
//! the origin, negative coordinates, many frames.

mod common;

use glam::{IVec3, Vec3, Vec4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scage::map::hash_table::probe_stats;
use scage::map::voxel::{hash_key, pack_key};
use scage::map::{CpuVoxelMap, GpuVoxelMap, MapConfig};

/// Inserts `keys` one by one into a linear-probing table of `slots` slots
/// (the GPU's probe order: from `hash_key & mask`, one slot at a time);
/// returns the key array, or the first key that needed more than `max_probes`.
fn fill(slots: usize, keys: &[[u32; 2]], max_probes: u32) -> Result<Vec<u32>, [u32; 2]> {
    let mask = slots as u32 - 1;
    let mut table = vec![u32::MAX; 2 * slots];
    for k in keys {
        let mut s = hash_key(*k) & mask;
        let mut probes = 0;
        loop {
            if probes == max_probes {
                return Err(*k);
            }
            let at = 2 * s as usize;
            if table[at] == u32::MAX {
                table[at..at + 2].copy_from_slice(k);
                break;
            }
            if table[at..at + 2] == *k {
                break;
            }
            s = (s + 1) & mask;
            probes += 1;
        }
    }
    Ok(table)
}

/// `n` distinct keys of the given shape around `centre` (voxel or block coordinates).
fn key_set(shape: &str, centre: IVec3, n: usize, rng: &mut ChaCha8Rng) -> Vec<[u32; 2]> {
    let mut seen = std::collections::HashSet::new();
    let side = (n as f64).sqrt().ceil() as i32;
    let cube = (n as f64).cbrt().ceil() as i32;
    let mut out = Vec::with_capacity(n);
    let mut i = 0i32;
    while out.len() < n {
        let c = match shape {
            // Uniform in a box a few times larger than the set.
            "random" => IVec3::new(
                rng.random_range(-4 * cube..4 * cube),
                rng.random_range(-4 * cube..4 * cube),
                rng.random_range(-4 * cube..4 * cube),
            ),
            // A dense cube: every key of a solid block of space.
            "cube" => IVec3::new(i % cube, (i / cube) % cube, i / (cube * cube)),
            // Walls and a floor: planes of consecutive keys, like scanned surfaces.
            "planes" => match i % 3 {
                0 => IVec3::new((i / 3) % side, (i / 3) / side, 0),
                1 => IVec3::new(0, (i / 3) % side, (i / 3) / side),
                _ => IVec3::new((i / 3) % side, side, (i / 3) / side),
            },
            // A thin shell: the end voxels of rays at one range (the sky at 5 m).
            _ => {
                let d = Vec3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.2..1.0f32),
                )
                .normalize();
                (d * 2.0 * cube as f32 * 3.0).round().as_ivec3()
            }
        };
        i += 1;
        let k = pack_key(centre + c).expect("in range");
        if seen.insert(k) {
            out.push(k);
        }
    }
    out
}

#[test]
fn no_probe_sequence_reaches_its_limit_at_the_growth_load() {
    let config = MapConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let far = (1 << 20) - 5000;
    for centre in [
        IVec3::ZERO,
        IVec3::new(-37, -5, -2),
        IVec3::new(-far, far, -far),
        IVec3::new(far, -3, 12_345),
    ] {
        for shape in ["random", "cube", "planes", "shell"] {
            for log2 in [10, 16, 20] {
                let slots = 1usize << log2;
                let n = (config.max_load as f64 * slots as f64) as usize;
                let keys = key_set(shape, centre, n, &mut rng);
                let table = fill(slots, &keys, config.max_probes).unwrap_or_else(|k| {
                    panic!(
                        "{shape} keys at {centre}: {k:?} ran past {} probes",
                        config.max_probes
                    )
                });
                let stats = probe_stats(&table);
                assert_eq!(stats.used as usize, n);
                // No insert could run out of probes; and clustered keys probe
                // like random ones (linear probing at load 0.6: 1.75 on average).
                assert!(
                    stats.longest_run < config.max_probes && stats.mean < 2.0,
                    "{shape} keys at {centre}, 2^{log2} slots: {stats:?}"
                );
            }
        }
    }
}

/// `frames` frames of `rays` ray ends from a sensor walking from `start`:
/// rays pointing up return nothing (free to 5 m, an open ceiling), the
/// others hit the floor or a wall within 5 m.
fn walk_frames(start: Vec3, frames: usize, rays: usize, seed: u64) -> (Vec<Vec4>, Vec<Vec3>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut ends, mut origins) = (Vec::new(), Vec::new());
    for f in 0..frames {
        let origin = start + Vec3::new(0.35 * f as f32, 0.1 * (f as f32).sin(), 0.0);
        let wall_x = start.x + 0.35 * frames as f32 + 2.0;
        for _ in 0..rays {
            let d = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0f32),
            )
            .normalize();
            let floor_t = if d.z < -0.05 {
                (origin.z - start.z + 1.2) / -d.z
            } else {
                f32::MAX
            };
            let wall_t = if d.x > 0.05 {
                (wall_x - origin.x) / d.x
            } else {
                f32::MAX
            };
            let t = floor_t.min(wall_t);
            ends.push(if t < 5.0 {
                (origin + t * d).extend(1.0)
            } else {
                (origin + 5.0 * d).extend(2.0)
            });
        }
        origins.push(origin);
    }
    (ends, origins)
}

#[test]
fn tables_grow_only_at_the_load_threshold_and_hold_only_what_the_map_needs() {
    let ctx = common::gpu();
    let config = MapConfig {
        initial_blocks: 16,
        initial_points: 16,
        ..Default::default()
    };
    let max_load = config.max_load as f64;
    for (start, seed) in [
        (Vec3::new(0.3, -0.2, 1.2), 1),
        (Vec3::new(-2047.7, -3000.1, -801.0), 2),
    ] {
        let (ends, origins) = walk_frames(start, 40, 3000, seed);
        let mut gpu = GpuVoxelMap::new(&ctx, config).unwrap();
        let mut cpu = CpuVoxelMap::new(config).unwrap();
        let per = ends.len() / origins.len();
        for (f, o) in origins.iter().enumerate() {
            let frame = &ends[f * per..(f + 1) * per];
            gpu.integrate_ray_ends(&ctx, frame, std::slice::from_ref(o))
                .unwrap();
            cpu.integrate_frame(frame, *o).unwrap();
            // At or below the growth load no insert can run out of probes.
            let stats = gpu.stats();
            let tables = [
                (stats.blocks_used, stats.block_slots),
                (stats.points_used, stats.point_slots),
            ];
            for ((used, slots), probes) in tables.into_iter().zip(gpu.probe_stats(&ctx).unwrap()) {
                if used as f64 <= max_load * slots as f64 {
                    assert!(
                        probes.longest_run < config.max_probes,
                        "frame {f}: {probes:?}"
                    );
                }
            }
        }
        let log = gpu.growth_log();
        assert!(log.len() >= 8, "expected several growths: {log:?}");
        for g in log {
            assert!(
                g.used as f64 > max_load * g.slots as f64,
                "{} grew below its load threshold at {start}: {g:?}",
                g.table
            );
        }
        let stats = gpu.stats();
        // P̃ holds exactly the voxels with a return: about half of the rays
        // return nothing, and their end voxels take no slot.
        assert_eq!(stats.points_used as usize, cpu.point_count());
        assert_eq!(stats.blocks_used as usize, cpu.block_count());
        let needed = |n: usize| ((n as f64 / max_load).ceil() as u32).next_power_of_two();
        assert!(
            stats.point_slots <= 2 * needed(cpu.point_count()),
            "{stats:?}"
        );
        assert!(
            stats.block_slots <= 2 * needed(cpu.block_count()),
            "{stats:?}"
        );
        assert!(cpu.point_count() > 20_000, "{}", cpu.point_count());
        common::assert_same_map(&gpu.mirror, &cpu);
        common::assert_same_map(&gpu.read_all(&ctx).unwrap(), &cpu);
    }
}
