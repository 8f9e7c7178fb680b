//! `scage` command line: parses flags ([`args`]), calls the job a command
//! names (`jobs`), prints its summary and one-line errors.

pub mod args;

use std::process::ExitCode;

use clap::Parser;

use crate::anomaly::backend::NnBackend;
use crate::gpu::{GpuContext, GpuOptions, context};
use crate::jobs;
use crate::{Error, Result};
use args::{BenchArgs, BenchCommand, Cli, Command, ProfileCommand, SceneCommand, profile_matrices};

/// Parses the process's arguments and runs the command; the binary's `main`.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("scage: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn gpu(cli: &Cli) -> Result<GpuContext> {
    let options = GpuOptions::default().with_overrides(cli.adapter.clone(), cli.backend.clone())?;
    let ctx = GpuContext::new(&options)?;
    eprintln!("scage: using GPU adapter {}", ctx.describe());
    Ok(ctx)
}

fn print_json<T: serde::Serialize>(value: &T) {
    print_text(&format!(
        "{}\n",
        serde_json::to_string_pretty(value).expect("serialisable")
    ));
}

fn print_text(text: &str) {
    use std::io::Write;
    // A closed pipe (e.g. `| head`) is not an error worth a panic.
    let _ = std::io::stdout().write_all(text.as_bytes());
}

/// Runs one parsed command.
pub fn run(cli: &Cli) -> Result<()> {
    match &cli.command {
        Command::Adapters => {
            let options = GpuOptions::default().with_overrides(None, cli.backend.clone())?;
            let adapters = context::list_adapters(options.backends);
            if adapters.is_empty() {
                return Err(Error::NoAdapter {
                    details: "none listed".into(),
                });
            }
            for a in adapters {
                println!("{}", context::describe_adapter(&a));
            }
        }
        Command::Scene(command) => scene(command)?,
        Command::Render(args) => {
            let scene = args.scene.load()?;
            let job = args.job()?;
            let ctx = match args.device {
                jobs::RenderDevice::Gpu => Some(gpu(cli)?),
                jobs::RenderDevice::Cpu => None,
            };
            let summary = jobs::render(ctx.as_ref(), &scene, &job)?;
            eprintln!(
                "scage: wrote {} frame(s) of {} to {}",
                summary.frames.len(),
                scene.name,
                args.out.display()
            );
        }
        Command::Map(args) if args.follow => {
            let dir = args.log.frames.clone().unwrap_or_default();
            let opts = args.log.options(args.scene.up, args.camera.max_depth)?;
            let format = args.log.format;
            let open = || crate::logs::open(&dir, format, &opts);
            let job = args.log.job(args.map.config(), &args.out);
            let follow = jobs::log_map::FollowOptions {
                poll_s: args.poll_s,
                idle_s: args.idle_s,
            };
            eprintln!(
                "scage: following {} (every {} s{}); outputs in {}",
                dir.display(),
                args.poll_s,
                args.idle_s
                    .map_or(", until interrupted".to_string(), |s| format!(
                        ", until {s} s without a frame"
                    )),
                args.out.display()
            );
            let s = jobs::log_map::follow_log(&gpu(cli)?, &open, &job, &follow, &mut |s| {
                eprintln!(
                    "scage: {} frames, {:.2} m³ observed, {} P̃ points",
                    s.frames, s.observed_volume_m3, s.point_store_points
                )
            })?;
            eprintln!("scage: stopped following after {} frames", s.frames);
        }
        Command::Map(args) => {
            if let Some(source) = args.log.open(args.scene.up, args.camera.max_depth)? {
                let job = args.log.job(args.map.config(), &args.out);
                let (_, s) = jobs::log_map::map_log(&gpu(cli)?, source.as_ref(), &job)?;
                let mean_ms = s.integrate_ms.iter().sum::<f64>() / s.frames.max(1) as f64;
                eprintln!(
                    "scage: {} frames of {}: {:.2} m³ observed ({} free, {} occupied voxels), \
                     {} P̃ points, {mean_ms:.1} ms per frame to integrate; wrote {}",
                    s.frames,
                    s.source,
                    s.observed_volume_m3,
                    s.free_voxels,
                    s.occupied_voxels,
                    s.point_store_points,
                    args.out.display()
                );
                return Ok(());
            }
            let scene = args.scene.load()?;
            let job = args.job()?;
            let summary = jobs::map(&gpu(cli)?, &scene, &job)?;
            eprintln!(
                "scage: {} frames of {}: coverage {:.1} %, Chamfer {:.3} x 1e-3 m²; wrote {}",
                summary.frames,
                scene.name,
                100.0 * summary.coverage,
                summary.surface.chamfer_e3,
                args.out.display()
            );
        }
        Command::Anomalies(args) if args.log.frames.is_some() => {
            let source = args
                .log
                .open(args.scene.up, args.camera.max_depth)?
                .ok_or_else(|| crate::Error::invalid("--frames", "no sensor log given"))?;
            let ctx = gpu(cli)?;
            let job = args.log.job(crate::map::MapConfig::default(), &args.out);
            let (map, _) = jobs::log_map::map_log(&ctx, source.as_ref(), &job)?;
            let frames = jobs::log_map::selected(source.as_ref(), &job);
            let n = args.log_views.clamp(1, frames.len().max(1));
            let views: Vec<usize> = (0..n)
                .map(|i| frames[i * (frames.len() - 1) / (n - 1).max(1)])
                .collect();
            let m = args.model.load(Some(&ctx))?;
            let score = args.scoring.config();
            let mut scorer = m.scorer(score);
            print_json(&jobs::anomalies::log_anomalies(
                &map,
                source.as_ref(),
                &views,
                &mut scorer,
                &args.surface.filter(),
                args.pca_level,
                &args.out,
            )?);
        }
        Command::NextView(args) => {
            let Some(source) = args.log.open(args.up, args.max_depth)? else {
                return Err(crate::Error::invalid(
                    "--frames",
                    "next-view plans on a sensor log: give --frames FOLDER",
                ));
            };
            let ctx = gpu(cli)?;
            let job = args.job()?;
            let model = match job.policy.kind {
                crate::policy::PolicyKind::Scage => Some(args.model.load(Some(&ctx))?),
                _ => None,
            };
            let s = jobs::next_view::next_view(&ctx, source.as_ref(), model.as_ref(), &job)?;
            match &s.chosen {
                Some(c) => eprintln!(
                    "scage: {} on {} frames of {}: next view at {} (yaw {:.0}°, pitch {:.0}°), \
                     path {:.2} m, {} candidates; wrote {}",
                    s.policy,
                    s.map.frames,
                    s.map.source,
                    c.pose.position,
                    c.pose.yaw_rad.to_degrees(),
                    c.pose.pitch_rad.to_degrees(),
                    c.path_length_m,
                    s.ranked.len(),
                    args.out.display()
                ),
                None => eprintln!(
                    "scage: {} on {} frames of {}: no valid reachable view (see policy_stats \
                     in next_view.json); wrote {}",
                    s.policy,
                    s.map.frames,
                    s.map.source,
                    args.out.display()
                ),
            }
        }
        Command::Anomalies(args) => {
            let scene = args.scene.load()?;
            let job = args.job()?;
            let ctx = gpu(cli)?;
            let m = args.model.load(Some(&ctx))?;
            let mut scorer = m.scorer(job.score);
            print_json(&jobs::anomalies::anomalies(
                &ctx,
                &scene,
                &mut scorer,
                &job,
            )?);
        }
        Command::Explore(args) => {
            let mut scene = args.scene.load()?;
            let start_pose = args.start_pose()?;
            match start_pose {
                // The episode checks it (free, in bounds and height band).
                Some(p) => scene.start_poses = vec![p],
                None if scene.start_poses.is_empty() => {
                    scene.ensure_start_poses(crate::scene::SAMPLED_STARTS)?;
                    eprintln!(
                        "scage: {} lists no start poses; sampled {} (see `scage scene starts`)",
                        scene.name,
                        scene.start_poses.len()
                    );
                }
                None => {}
            }
            let cfg = args.episode_config()?;
            let ctx = gpu(cli)?;
            eprintln!(
                "scage: depth rendered by {}",
                cfg.renderer.describe(&ctx, "kernel")
            );
            eprintln!(
                "scage: map integrated by {}",
                cfg.map_choice.describe(&ctx, "kernels")
            );
            let spec = args.spec();
            let model = match spec.kind {
                crate::policy::PolicyKind::Scage => Some(args.model.load(Some(&ctx))?),
                _ => None,
            };
            let r = jobs::explore::explore(
                &ctx,
                &scene,
                args.start,
                &spec,
                model.as_ref(),
                &cfg,
                &args.out,
            )?;
            eprintln!(
                "scage: {} on {} from start {}: {} steps, coverage {:.1} %, Chamfer {:.2} x 1e-3 m², path {:.1} m ({}); wrote {}",
                r.policy,
                scene.name,
                args.start,
                r.steps,
                100.0 * r.coverage,
                r.surface.chamfer_e3,
                r.path_length_m,
                r.stop_reason,
                args.out.display()
            );
        }
        Command::Train(args) => {
            // The frontier trajectories run episodes, which need the GPU
            // context whatever backend trains.
            let frontier = args.map_trajectory == crate::train::observed::MapTrajectory::Frontier;
            let ctx = match args.nn_backend {
                NnBackend::Flex if !frontier => None,
                _ => Some(gpu(cli)?),
            };
            let md = crate::anomaly::backend::choose_device(ctx.as_ref(), args.nn_backend)?;
            eprintln!("scage: training on {}", md.description);
            print_json(&crate::train::train(
                &args.config(),
                &args.out,
                args.resume,
                &md,
                ctx.as_ref(),
            )?);
        }
        Command::Calibrate(args) => {
            let ctx = match args.nn_backend {
                NnBackend::Flex => None,
                _ => Some(gpu(cli)?),
            };
            let md = crate::anomaly::backend::choose_device(ctx.as_ref(), args.nn_backend)?;
            let (model, mut meta) = crate::anomaly::weights::load(&args.weights, &md.device)?;
            let q = crate::train::calibrate::complete_q99(&model, &meta, &md, args.scenes)?;
            meta.complete_q99_m = Some(q);
            let sidecar = crate::anomaly::weights::meta_path(&args.weights);
            crate::export::write_atomic(
                &sidecar,
                &serde_json::to_vec_pretty(&meta).expect("meta serialises"),
            )?;
            eprintln!(
                "scage: |Δ| 99th percentile on {} complete apartments: {q:.4} m; wrote {}",
                args.scenes,
                sidecar.display()
            );
        }
        Command::Profile(command) => profile(cli, command)?,
        Command::Bench(args) => bench(cli, args)?,
    }
    Ok(())
}

fn scene(command: &SceneCommand) -> Result<()> {
    match command {
        SceneCommand::List => {
            for line in jobs::scene::scene_list() {
                println!("{line}");
            }
        }
        SceneCommand::Info(args) => print_json(&jobs::scene_info(&args.load()?)),
        SceneCommand::Generate {
            seed,
            rooms,
            size,
            out,
        } => print_json(&jobs::scene::scene_generate(
            *seed,
            *rooms,
            size.as_deref(),
            out,
        )?),
        SceneCommand::Starts {
            scene,
            n,
            seed,
            bounds_are_walls,
            out,
        } => {
            let loaded = scene.load()?;
            let cfg = crate::scene::starts::StartConfig {
                bounds_are_walls: *bounds_are_walls,
                ..Default::default()
            };
            let starts = jobs::scene::scene_starts(&loaded, *n, *seed, &cfg)?;
            if let Some(out) = out {
                jobs::scene::write_starts_suite(
                    out,
                    &scene.scene,
                    scene.up,
                    scene.scale,
                    scene.free_space,
                    &starts,
                )?;
                eprintln!(
                    "scage: wrote {} with {} start pose(s)",
                    out.display(),
                    starts.len()
                );
            }
            print_json(&starts);
        }
        SceneCommand::Export { scene, out } => {
            jobs::scene_export(&scene.load()?, out)?;
            eprintln!("scage: wrote {}", out.display());
        }
    }
    Ok(())
}

fn profile(cli: &Cli, command: &ProfileCommand) -> Result<()> {
    match command {
        ProfileCommand::Map {
            scene,
            camera,
            frames,
            pose,
            candidates,
            grid,
            repeats,
        } => {
            let scene = scene.load()?;
            let poses = profile_matrices(&scene, pose, *frames)?;
            let k = camera.intrinsics()?;
            let ctx = gpu(cli)?;
            print_json(&jobs::profile_map(
                &ctx,
                &scene,
                &k,
                &poses,
                *candidates,
                *grid,
                *repeats,
            )?);
        }
        ProfileCommand::DeltaNet {
            presets,
            backends,
            chunk_points,
            batch,
            repeats,
            no_train,
        } => {
            let ctx = if backends.iter().any(|b| *b != NnBackend::Flex) {
                Some(gpu(cli)?)
            } else {
                None
            };
            print_json(&jobs::profile_net::profile_delta_net(
                ctx.as_ref(),
                presets,
                backends,
                *chunk_points,
                *batch,
                *repeats,
                !no_train,
            )?);
        }
        ProfileCommand::Render {
            scene,
            camera,
            poses,
            pose,
            repeats,
        } => {
            let scene = scene.load()?;
            let matrices = profile_matrices(&scene, pose, *poses)?;
            let k = camera.intrinsics()?;
            let ctx = gpu(cli)?;
            print_json(&jobs::profile_render(
                &ctx, &scene, &k, &matrices, *repeats,
            )?);
        }
    }
    Ok(())
}

/// `scage bench compare A B`: the paired table on stdout (and in `out`).
fn bench_compare(
    a: &std::path::Path,
    b: &std::path::Path,
    pairs: &[String],
    out: Option<&std::path::Path>,
) -> Result<()> {
    use crate::bench::compare::{compare_folders, compare_markdown, parse_pairs};
    let cmp = compare_folders(a, b, &parse_pairs(pairs)?)?;
    let md = compare_markdown(&cmp, a, b);
    if let Some(path) = out {
        crate::export::write_atomic(path, md.as_bytes())?;
        eprintln!("scage: wrote {}", path.display());
    }
    print_text(&md);
    Ok(())
}

fn bench(cli: &Cli, args: &BenchArgs) -> Result<()> {
    let mut failed = 0;
    let out = match &args.command {
        Some(BenchCommand::Merge { shards, out }) => {
            let n = crate::bench::merge(shards, out)?;
            eprintln!("scage: merged {n} new episode(s) into {}", out.display());
            out
        }
        Some(BenchCommand::Report { out }) => out,
        Some(BenchCommand::Compare { a, b, pairs, out }) => {
            return bench_compare(a, b, pairs, out.as_deref());
        }
        None => {
            let req = args.run.request();
            // Bad flags are reported before the GPU is opened.
            req.policy_specs()?;
            req.shard()?;
            let ctx = gpu(cli)?;
            let o = jobs::bench::run(&ctx, &req, || args.run.model.load(Some(&ctx)))?;
            eprintln!(
                "scage: bench {} shard {}/{}: ran {} episode(s), {} already done, {} failed",
                o.suite,
                o.shard.0,
                o.shard.1,
                o.ran,
                o.already_done,
                o.failed.len()
            );
            failed = o.failed.len();
            &args.run.out
        }
    };
    let rep = jobs::bench::report(out)?;
    eprintln!(
        "scage: report of {} scene(s) × {} policies in {}/report.md",
        rep.scenes.len(),
        rep.policies.len(),
        out.display()
    );
    if failed > 0 {
        return Err(Error::invalid(
            "bench",
            format!(
                "{failed} episode(s) failed (listed in {}/report.md, records in episodes/*.failed.json); \
                 rerun the same command to retry only those",
                out.display()
            ),
        ));
    }
    Ok(())
}
