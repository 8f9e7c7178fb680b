//! Kernel throughput, GPU kernel beside its CPU twin on the same inputs
//! (criterion reports elements/s = rays/s or pixels/s for each).
//! `cargo bench --bench kernels`; set SCAGE_ADAPTER to pick an adapter.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use scage::gpu::GpuContext;
use scage::jobs::profile_poses;
use scage::scene::Scene;
use scage::scene::bvh::FlatBvh;
use scage::sensor::back_project::{BackProjector, back_project_cpu};
use scage::sensor::camera::Intrinsics;
use scage::sim::render::DepthRenderer;
use scage::sim::render_cpu::render_depth_cpu;

fn scenes() -> Vec<Scene> {
    let mut out = vec![Scene::load("proc:default", &Default::default()).unwrap()];
    let van_gogh = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/real/van_gogh_room/van-gogh-room.mesh.ply"
    );
    if std::path::Path::new(van_gogh).exists() {
        out.push(Scene::load(van_gogh, &Default::default()).unwrap());
    }
    out
}

fn depth_render(c: &mut Criterion) {
    let ctx = GpuContext::from_env().expect("GPU adapter");
    eprintln!("adapter: {}", ctx.describe());
    let k = Intrinsics::default();
    for scene in scenes() {
        let bvh = FlatBvh::build(&scene.mesh).unwrap();
        let poses = profile_poses(&scene, 4);
        let renderer = DepthRenderer::new(&ctx, &bvh).unwrap();
        let label = scene.name.rsplit('/').next().unwrap().to_string();
        let mut g = c.benchmark_group(format!("depth_render/{label}"));
        g.throughput(Throughput::Elements((k.pixel_count() * poses.len()) as u64));
        g.sample_size(10);
        g.bench_function("gpu", |b| {
            b.iter(|| renderer.render_batch(&ctx, &k, &poses).unwrap())
        });
        g.bench_function("cpu_twin", |b| {
            b.iter(|| render_depth_cpu(&bvh, &k, &poses).unwrap())
        });
        g.finish();
    }
}

fn back_project(c: &mut Criterion) {
    let ctx = GpuContext::from_env().expect("GPU adapter");
    let scene = Scene::load("proc:default", &Default::default()).unwrap();
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let k = Intrinsics::default();
    let frames = render_depth_cpu(&bvh, &k, &profile_poses(&scene, 4)).unwrap();
    let bp = BackProjector::new(&ctx).unwrap();
    let mut g = c.benchmark_group("back_project");
    g.throughput(Throughput::Elements(
        (k.pixel_count() * frames.len()) as u64,
    ));
    g.sample_size(10);
    g.bench_function("gpu", |b| b.iter(|| bp.run(&ctx, &frames, true).unwrap()));
    g.bench_function("cpu_twin", |b| {
        b.iter(|| back_project_cpu(&frames, true).unwrap())
    });
    g.finish();
}

fn map_integrate_and_gain(c: &mut Criterion) {
    use scage::map::info_gain::{InfoGain, info_gain_cpu};
    use scage::map::{CpuVoxelMap, GpuVoxelMap, MapConfig};
    let ctx = GpuContext::from_env().expect("GPU adapter");
    let scene = Scene::load("proc:default", &Default::default()).unwrap();
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let k = Intrinsics::default();
    let frames = render_depth_cpu(&bvh, &k, &profile_poses(&scene, 4)).unwrap();
    let ends: Vec<_> = frames
        .iter()
        .map(|f| back_project_cpu(std::slice::from_ref(f), true).unwrap())
        .collect();
    let mut g = c.benchmark_group("map_integrate_4_frames");
    g.throughput(Throughput::Elements(
        (k.pixel_count() * frames.len()) as u64,
    ));
    g.sample_size(10);
    for discretize in [true, false] {
        let config = MapConfig {
            discretize,
            initial_blocks: 1 << 14,
            ..Default::default()
        };
        let label = if discretize {
            "discretized"
        } else {
            "per_pixel"
        };
        let mut map = GpuVoxelMap::new(&ctx, config).unwrap();
        g.bench_function(format!("gpu_{label}"), |b| {
            b.iter(|| {
                map.reset(&ctx).unwrap();
                map.integrate_frames(&ctx, &frames, true).unwrap();
            })
        });
        g.bench_function(format!("cpu_twin_{label}"), |b| {
            b.iter(|| {
                let mut map = CpuVoxelMap::new(config).unwrap();
                for (f, e) in frames.iter().zip(&ends) {
                    map.integrate_frame(e, f.world_from_camera.w_axis.truncate())
                        .unwrap();
                }
            })
        });
    }
    g.finish();

    let mut map = GpuVoxelMap::new(&ctx, MapConfig::default()).unwrap();
    map.integrate_frames(&ctx, &frames, true).unwrap();
    let grid = Intrinsics::from_fov(64, 64, k.hfov_rad(), k.max_depth_m);
    let candidates: Vec<_> = profile_poses(&scene, 100);
    let ig = InfoGain::new(&ctx).unwrap();
    let mut g = c.benchmark_group("info_gain_100x64x64");
    g.throughput(Throughput::Elements(
        (grid.pixel_count() * candidates.len()) as u64,
    ));
    g.sample_size(10);
    g.bench_function("gpu", |b| {
        b.iter(|| ig.compute(&ctx, &map, &candidates, &grid).unwrap())
    });
    g.bench_function("cpu_twin", |b| {
        b.iter(|| info_gain_cpu(&map.mirror, &candidates, &grid).unwrap())
    });
    g.finish();
}

criterion_group!(benches, depth_render, back_project, map_integrate_and_gain);
criterion_main!(benches);
