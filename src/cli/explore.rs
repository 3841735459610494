//! `qexplore explore`: one closed-loop exploration in the 2D simulator (contract:
//! `docs/cli.md`).
//!
//! Writes `DIR/run.json`, `DIR/map.svg` and `DIR/map.png` (each first to a temporary
//! file in `DIR`, then renamed, so a failed run leaves no partial file), shows a progress
//! bar on stderr, prints a one-screen summary on stderr and a short JSON summary on stdout.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{CliError, CliResult, emit_json, parse_json, read_file};
use eval::explore::{ExploreParams, PolicyKind, Progress, RobotMap, explore_with_map};
use eval::mapserver::OccupancyRaster;
use eval::plot::{MapPlot, landmark_knowledge, map_png, map_svg};
use eval::record::RunRecord;
use eval::world::World;

/// Arguments of this subcommand.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// `--world`: a world file (JSON), a built-in world (arena, office, field), a
    /// generated world `gen:KIND:SEED[:SIZE]` or a ROS map_server map (`.yaml`, with
    /// `--landmarks FILE` and `--start X,Y,THETA`). Default: the built-in default world.
    #[command(flatten)]
    pub world: super::world_arg::WorldArgs,
    /// Exploration policy.
    #[arg(long, default_value = "nbv")]
    pub policy: String,
    /// Seed of every random draw (simulator noise, sampling, policy).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Budget of planning decisions. Default: max(40, ⌈A/1.5⌉) for a map of A m² (the
    /// run also stops when no reachable frontier is left and nothing is left to gain).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Output directory.
    #[arg(long, default_value = "qexplore-out")]
    pub out: PathBuf,
    /// JSON file of exploration parameters (`eval::explore::ExploreParams`; missing
    /// fields keep their defaults; the other flags override it).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Landmark sensor: `range-bearing` (a depth camera) or `bearing` (a monocular
    /// camera: no range is used for landmarks anywhere; the scanner still maps obstacles).
    #[arg(long, default_value = "range-bearing")]
    pub sensor: String,
    /// Known obstacle map: `surfaces` (scan segments) or `tfg` (topological feature graph).
    #[arg(long, default_value = "surfaces")]
    pub map: String,
    /// Print the full parameters as JSON (the defaults, with `--params` applied when
    /// given) and exit: the file to copy and edit for `--params`.
    #[arg(long)]
    pub print_params: bool,
}

/// Load a world given on the command line (exit 2 with the fault named).
pub fn load_world(spec: Option<&str>) -> Result<World, CliError> {
    match spec {
        None => Ok(World::default_world()),
        Some(s) => eval::worldgen::load(s).map_err(|e| CliError::bad(format!("--world {s}: {e}"))),
    }
}

/// Exploration parameters from `--params FILE` (JSON of [`ExploreParams`], missing fields
/// default), validated; the defaults without a file. Exit 2 naming the fault.
pub fn load_params(path: Option<&Path>) -> Result<ExploreParams, CliError> {
    let Some(p) = path else {
        return Ok(ExploreParams::default());
    };
    let text = read_file(p)?;
    let params: ExploreParams = parse_json(&text, &format!("--params {}", p.display()))?;
    params
        .validate()
        .map_err(|e| CliError::bad(format!("--params {}: {e}", p.display())))?;
    Ok(params)
}

/// `--print-params`: the full parameters (defaults, or `--params FILE` validated and
/// applied) as pretty JSON on stdout.
pub fn print_params(path: Option<&Path>) -> CliResult {
    let params = load_params(path)?;
    let text = serde_json::to_string_pretty(&params).map_err(|e| CliError::Internal(e.into()))?;
    println!("{text}");
    Ok(())
}

/// Parse a policy name (exit 2 when unknown).
pub fn parse_policy(s: &str) -> Result<PolicyKind, CliError> {
    s.parse::<PolicyKind>()
        .map_err(|e| CliError::bad(format!("--policy: {e}")))
}

/// Make sure `dir` exists (creating it) and is writable; exit 2 otherwise. Leaves no file.
pub fn prepare_out_dir(dir: &Path) -> Result<(), CliError> {
    if dir.exists() && !dir.is_dir() {
        return Err(CliError::bad(format!(
            "--out {}: exists and is not a directory",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::bad(format!("--out {}: cannot create: {e}", dir.display())))?;
    let probe = dir.join(format!(".qexplore-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .map_err(|e| CliError::bad(format!("--out {}: not writable: {e}", dir.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Write every `(name, bytes)` into `dir` atomically per file: all go to temporary files
/// first; only when every write succeeded are they renamed into place.
pub fn write_outputs(dir: &Path, files: &[(&str, Vec<u8>)]) -> Result<(), CliError> {
    let tmp = |name: &str| dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let cleanup = || {
        for (name, _) in files {
            let _ = std::fs::remove_file(tmp(name));
        }
    };
    for (name, bytes) in files {
        if let Err(e) = std::fs::write(tmp(name), bytes) {
            cleanup();
            return Err(CliError::Internal(anyhow::anyhow!(
                "writing {}: {e}",
                dir.join(name).display()
            )));
        }
    }
    for (name, _) in files {
        if let Err(e) = std::fs::rename(tmp(name), dir.join(name)) {
            cleanup();
            return Err(CliError::Internal(anyhow::anyhow!(
                "renaming into {}: {e}",
                dir.join(name).display()
            )));
        }
    }
    Ok(())
}

/// Render the map pictures of a finished run: `(svg text, png bytes)`.
pub fn render_maps(
    world: &World,
    rec: &RunRecord,
    dir: &Path,
) -> Result<(String, Vec<u8>), CliError> {
    let plot = MapPlot {
        world,
        trajectory: &rec.trajectory,
        tfg_edges: &rec.tfg_edges,
        landmark_knowledge: landmark_knowledge(world, &rec.estimates),
        observed: &rec.landmarks_observed,
        title: format!(
            "qexplore: {} / {} / seed {}: mean ISC {:.3}, accuracy {:.3}, {:.1} m",
            rec.world,
            rec.policy,
            rec.seed,
            rec.final_score.mean_isc,
            rec.final_score.map_accuracy,
            rec.path_length
        ),
    };
    let svg = map_svg(&plot).map_err(|e| CliError::Internal(e.into()))?;
    // The bitmap backend writes to a path: render into a temporary file, read it back.
    let tmp = dir.join(format!(".map-render-{}.png", std::process::id()));
    let png = map_png(&plot, &tmp)
        .map_err(|e| CliError::Internal(e.into()))
        .and_then(|_| std::fs::read(&tmp).map_err(|e| CliError::Internal(e.into())));
    let _ = std::fs::remove_file(&tmp);
    Ok((svg, png?))
}

/// The one-screen summary printed on stderr at the end of a run.
pub fn summary(rec: &RunRecord, n_landmarks: usize, out: &Path) -> String {
    let f = &rec.final_score;
    let composed = f.triplets_estimated - f.triplets_observed;
    format!(
        "\n qexplore explore — world `{}`, policy `{}`, seed {}\n\
         ─────────────────────────────────────────────────────────\n\
         stopped            {}\n\
         simulated          {:.1} s in {} ticks of {} s, {} planning decisions\n\
         driven             {:.2} m, {} colliding ticks\n\
         landmarks seen     {} of {}\n\
         triplets known     {} of {} canonical ({} observed, {} composed)\n\
         map accuracy       {:.3}  (most probable state = truth, over known triplets)\n\
         observed accuracy  {:.3}  (same, over observed triplets only)\n\
         mean ISC           {:.3}  (0 = nothing known, 1 = every triplet certain)\n\
         mean DMSE          {:.3}  (over known triplets; uniform ≈ 0.975)\n\
         planning           median {:.1} ms, max {:.1} ms per decision\n\
         wall time          {:.1} s\n\
         wrote              {}/run.json, map.svg, map.png\n",
        rec.world,
        rec.policy,
        rec.seed,
        rec.stop_reason,
        rec.ticks as f64 * rec.dt,
        rec.ticks,
        rec.dt,
        rec.steps.len(),
        rec.path_length,
        rec.collisions,
        rec.landmarks_observed.len(),
        n_landmarks,
        f.triplets_estimated,
        f.triplets_total,
        f.triplets_observed,
        composed,
        f.map_accuracy,
        f.observed_accuracy,
        f.mean_isc,
        f.mean_dmse,
        rec.planning_ms.median,
        rec.planning_ms.max,
        rec.elapsed_ms / 1000.0,
        out.display(),
    )
}

/// The robot's own map as a map_server raster at 0.05 m: free where scanned, occupied
/// on the extracted surfaces, unknown elsewhere; the landmark cylinders at their
/// estimates are left free so a reload with `--landmarks` can place them.
pub fn robot_raster(map: &RobotMap) -> Result<OccupancyRaster, CliError> {
    let mut r =
        OccupancyRaster::from_robot_map(map.bounds, 0.05, &map.free_cells, map.cell, &map.segments)
            .map_err(|e| CliError::Internal(anyhow::anyhow!("robot map: {e}")))?;
    r.clear_discs(&map.landmarks, 0.05);
    Ok(r)
}

/// Run the subcommand.
pub fn run(args: Args) -> CliResult {
    if args.print_params {
        return print_params(args.params.as_deref());
    }
    let world = args.world.load()?;
    let policy = parse_policy(&args.policy)?;
    let mut params = load_params(args.params.as_deref())?;
    args.sensor
        .parse::<eval::explore::SensorMode>()
        .map_err(|e| CliError::bad(format!("--sensor: {e}")))?
        .apply(&mut params);
    if let Some(m) = args.max_steps {
        if m == 0 {
            return Err(CliError::bad("--max-steps: must be at least 1"));
        }
        params.core.max_steps = Some(m);
    }
    params.core.use_tfg = match args.map.as_str() {
        "surfaces" => false,
        "tfg" => true,
        m => {
            return Err(CliError::bad(format!(
                "--map: `{m}` is not one of surfaces, tfg"
            )));
        }
    };
    // The overrides are checked too, before anything is written.
    params.validate()?;
    prepare_out_dir(&args.out)?;

    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(params.core.budget(world.bounds).0 as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} decisions  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut on_progress = |p: &Progress| {
        bar.set_position(p.step as u64);
        bar.set_message(format!(
            "t {:.0} s, {:.1} m, {} landmarks, ISC {:.3}",
            p.t, p.path_length, p.landmarks_observed, p.mean_isc
        ));
    };
    let result = explore_with_map(
        &world,
        policy.build(&params.core),
        args.seed,
        &params,
        &mut on_progress,
    );
    bar.finish_and_clear();
    let (mut rec, robot_map) = result?;
    rec.elapsed_ms = started.elapsed().as_secs_f64() * 1000.0;

    let (svg, png) = render_maps(&world, &rec, &args.out)?;
    let json = serde_json::to_vec_pretty(&rec).map_err(|e| CliError::Internal(e.into()))?;
    let raster = robot_raster(&robot_map)?;
    write_outputs(
        &args.out,
        &[
            ("run.json", json),
            ("map.svg", svg.into_bytes()),
            ("map.png", png),
            ("map.yaml", raster.to_yaml("map.pgm").into_bytes()),
            ("map.pgm", raster.to_pgm()),
        ],
    )?;
    eprint!("{}", summary(&rec, world.landmarks.len(), &args.out));
    #[derive(serde::Serialize)]
    struct Out<'a> {
        world: &'a str,
        policy: &'a str,
        seed: u64,
        stop_reason: &'a str,
        collisions: usize,
        path_length: f64,
        #[serde(rename = "final")]
        final_score: &'a eval::record::FinalScore,
        run_json: String,
        map_svg: String,
        map_png: String,
        elapsed_ms: f64,
    }
    emit_json(&Out {
        world: &rec.world,
        policy: &rec.policy,
        seed: rec.seed,
        stop_reason: &rec.stop_reason,
        collisions: rec.collisions,
        path_length: rec.path_length,
        final_score: &rec.final_score,
        run_json: args.out.join("run.json").display().to_string(),
        map_svg: args.out.join("map.svg").display().to_string(),
        map_png: args.out.join("map.png").display().to_string(),
        elapsed_ms: rec.elapsed_ms,
    })
}
