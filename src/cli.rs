//! The command line: `snowfall render | inspect | export | study | select`, each flag checked
//! and turned into a call of the library (`docs/guide.md` describes every flag).
//!
//! Everything a user passes is checked before anything is written: a bad config or
//! flag is an input error (exit code 2) and leaves no file behind; so is an output
//! folder holding another scene's frames without `--force` (see [`crate::output`]).

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use clap::{Parser, Subcommand};

use crate::config;
use crate::error::{Error, Result};
use crate::frames::{parse_frame_list, parse_levels};
use crate::inspect::{check_options, parse_orientations, InspectOptions};
use crate::progress::{Mode, Progress};
use crate::render::{render_sequence, Event, SequenceOptions};
use crate::scene::Scene;

/// What `--help` prints after the subcommands.
const AFTER_HELP: &str = "\
Exit codes:
  0  done
  1  a failure while running (reading or writing a file, a full disk)
  2  bad input (a config key, a flag, a mesh or study file); nothing is written

Every config key: docs/config.md. Every flag: docs/guide.md, or snowfall <COMMAND> --help.";

/// Falling snow rendered frame by frame: every flake's polygons become 3D textures at
/// several resolutions, marched like a volume at one ray per pixel.
#[derive(Debug, Parser)]
#[command(
    name = "snowfall",
    version = env!("SNOWFALL_VERSION"),
    about,
    long_about = None,
    after_help = AFTER_HELP
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a scene's frames into out/SCENE/ as PNG or EXR files (frame_0000.png, ... or the scene's output.pattern).
    #[command(after_help = AFTER_HELP)]
    Render(RenderArgs),
    /// Build every texture a scene uses and print its size, on disk and in memory,
    /// and build time.
    #[command(after_help = AFTER_HELP)]
    Inspect(InspectArgs),
    /// Write one frame's flakes as world-space meshes (OBJ or PLY) and scene.json.
    #[command(after_help = AFTER_HELP)]
    Export(crate::export::ExportArgs),
    /// Sweep settings against a geometry reference: CSV, plots, report.md.
    #[command(after_help = AFTER_HELP)]
    Study(StudyArgs),
    /// Run one sweep as a study on several scenes and frame ranges, choose settings on
    /// some (train) and score them on the others (test): selection.csv, report.md.
    #[command(after_help = AFTER_HELP)]
    Select(SelectArgs),
    /// Write an animated GIF of a rendered shot at its fps and a contact sheet of
    /// every Nth frame, each tile labelled with its frame number.
    #[command(after_help = AFTER_HELP)]
    Preview(crate::preview::PreviewArgs),
    /// Report what a render's output folder holds: the scene, the frames expected,
    /// done (verified), missing, corrupt or untrusted, and claimed. Exit 0 when the
    /// shot is complete, 3 when it is not.
    #[command(after_help = STATUS_AFTER_HELP)]
    Status(crate::status::StatusArgs),
}

/// What `status --help` prints after its flags.
const STATUS_AFTER_HELP: &str = "\
Exit codes:
  0  the shot is complete: every frame file is in place and verified
  3  the shot is not complete (frames missing, corrupt, untrusted)
  1  a failure while reading
  2  bad input (not a render's output folder)

Every flag, and the JSON schema: docs/guide.md, section \"Rendering on a farm\".";

#[derive(Debug, clap::Args)]
pub struct SelectArgs {
    /// The selection file (TOML; see docs/studies.md).
    pub config: PathBuf,
    #[command(flatten)]
    pub run: SweepFlags,
}

#[derive(Debug, clap::Args)]
pub struct StudyArgs {
    /// The study file (TOML; see docs/studies.md).
    pub config: PathBuf,
    #[command(flatten)]
    pub run: SweepFlags,
    /// On a farm: measure only this worker's share of the points missing, those at
    /// positions I, I+N, ... of the study's list, into DIR/points/ (`auto`: I and N
    /// from a Slurm job array or a Kubernetes Indexed Job, as `render --shard`). A
    /// later `snowfall study` without it merges them and writes the report.
    #[arg(long, value_name = "I/N|auto", allow_hyphen_values = true)]
    pub shard: Option<String>,
    /// On a farm: measure whichever missing points no other worker has done or
    /// claimed (DIR/.claims/NAME, made with O_EXCL), into DIR/points/. Not with
    /// --shard.
    #[arg(long)]
    pub claim: bool,
    /// Seconds a point's claim lasts without its holder's heartbeat before another
    /// worker takes it over, 1 to 86400; also how old another host's temporary file
    /// must be to count as stale. Default: 120.
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    pub lease: Option<String>,
}

/// The flags `study` and `select` share.
#[derive(Debug, clap::Args)]
pub struct SweepFlags {
    /// The folder that receives the results (a selection: each study in a folder of
    /// its own). Default: out/NAME, the study's or selection's name.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads, 1 to 256. Default: one per core. Times depend on it; images,
    /// errors and a selection's choice do not.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub threads: Option<String>,
    /// Measure every point again instead of keeping the ones a previous run of the
    /// same study finished.
    #[arg(long)]
    pub fresh: bool,
    /// Print no progress bar and no summary.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// The scene config (TOML); its `[texture] method` list names the methods shown.
    pub config: PathBuf,
    /// Build the basic type with each of these orientation counts at every level
    /// (comma-separated, each 1 to 8192), one table section per count, e.g.
    /// `4,6,8,12,16`. Default: the config's `texture.orientations`.
    #[arg(long, value_name = "N,N,...", allow_hyphen_values = true)]
    pub orientations: Option<String>,
    /// Levels to build, as a Rust range (0 = the finest): `A..B` builds A up to but
    /// not including B; `A..`, `..B`, or `K` for level K alone. Default: all.
    #[arg(long, value_name = "A..B", allow_hyphen_values = true)]
    pub levels: Option<String>,
    /// Texture memory budget in MiB (1 to 1048576), checked for every method and
    /// orientation count before anything is built. Overrides
    /// `texture.memory_budget_mib`.
    #[arg(long, value_name = "MIB", allow_hyphen_values = true)]
    pub memory_budget: Option<String>,
    /// Override a config key: KEY a dotted key (`output.width`), VALUE in TOML syntax
    /// (`--set output.width=1920 --set texture.method=improved`; a bare word is a
    /// string). Repeatable; checked like the key in the file. Applied before the scene
    /// hash, so `--resume` tells an overridden scene from the file's.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Print no progress lines (the tables still go to stdout).
    #[arg(long)]
    pub quiet: bool,
    /// Write every texture as DIR/pP_METHOD_lL.snowtex (pP_METHOD_lL_oN.snowtex with
    /// --orientations) and every polygon model as DIR/pP.obj (and .mtl when coloured).
    #[arg(long, value_name = "DIR")]
    pub write: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The scene config (TOML); every key is documented in docs/config.md.
    pub config: PathBuf,
    /// Frames to render by number (from `output.first_frame`, default 0): `A..B`
    /// renders A up to but not including B; `A..` runs to the end of the shot, `..B`
    /// starts at its first frame, `K` renders frame K alone; `A..B:S` every S-th frame
    /// from A; and comma-separated lists of these (`1,5,9`, `0..10,20..30`).
    /// Default: the whole shot.
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub frames: Option<String>,
    /// The order frames are rendered in: `ascending`, or `binary` (the first, the
    /// last, the middle, then the quarters, ...: a shot stopped part way already
    /// shows its whole length).
    #[arg(long, value_name = "ORDER", allow_hyphen_values = true)]
    pub order: Option<String>,
    /// Render only this worker's share of the frames: `I/N` takes the frames at
    /// positions I, I+N, I+2N, ... of the list (in render order; 0 <= I < N). `auto`
    /// takes I and N from a Slurm job array (SLURM_ARRAY_TASK_*) or a Kubernetes
    /// Indexed Job (JOB_COMPLETION_INDEX, with N from `auto/N` or SNOWFALL_SHARDS).
    #[arg(long, value_name = "I/N|auto", allow_hyphen_values = true)]
    pub shard: Option<String>,
    /// Share the frames with any other workers rendering into the folder: each frame
    /// is claimed (DIR/.claims/NNNN, made with O_EXCL) before it is rendered; frames
    /// done or claimed by a live worker are passed over, and a claim whose lease ran
    /// out is taken over. Skips the frames in place, as --resume does. Not with --shard.
    #[arg(long)]
    pub claim: bool,
    /// Seconds a claim lasts without its holder's heartbeat (every quarter of it)
    /// before another worker takes it over, 1 to 86400; also how old another host's
    /// temporary file must be to count as stale. Default: 120.
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    pub lease: Option<String>,
    /// The folder that receives the frames. Default: out/NAME, the scene's name.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads, 1 to 256. Default: one per core. The images do not depend on it.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub threads: Option<String>,
    /// Print no progress bar and no summary.
    #[arg(long)]
    pub quiet: bool,
    /// The renderer, `volume` (the 3D textures) or `geometry` (the triangle
    /// reference). Overrides `[render] renderer`.
    #[arg(long, value_name = "NAME", allow_hyphen_values = true)]
    pub renderer: Option<String>,
    /// Samples per pixel of the geometry renderer, 1 to 4096. Overrides `[render] spp`.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub spp: Option<String>,
    /// The frame files' format: `png` (8-bit sRGB), `png16` (16-bit sRGB) or `exr`
    /// (linear, RGBA, with `output.channels`). Overrides `[output] format`.
    #[arg(long, value_name = "NAME", allow_hyphen_values = true)]
    pub format: Option<String>,
    /// Skip frames already in the folder that are complete: each is decoded as a PNG
    /// of the scene's size, and the folder's .snowfall-scene marker must be this
    /// scene's. A truncated or corrupt frame is rendered again.
    #[arg(long)]
    pub resume: bool,
    /// Render into a folder that holds another scene's frames (a .snowfall-scene
    /// marker of another scene, or frame_*.png files and no marker). Deletes nothing;
    /// the marker is rewritten for this scene.
    #[arg(long)]
    pub force: bool,
    /// Texture memory budget in MiB (1 to 1048576): a scene whose textures could
    /// need more is refused before any is built. Overrides `texture.memory_budget_mib`.
    #[arg(long, value_name = "MIB", allow_hyphen_values = true)]
    pub memory_budget: Option<String>,
    /// Override a config key: KEY a dotted key (`output.width`), VALUE in TOML syntax
    /// (`--set output.width=1920 --set texture.method=improved`; a bare word is a
    /// string). Repeatable; checked like the key in the file. Applied before the scene
    /// hash, so `--resume` tells an overridden scene from the file's.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// Applies `--memory-budget` to `desc`; a bad value is an input error naming the flag.
pub fn apply_memory_budget(desc: &mut config::SceneDesc, mib: Option<&str>) -> Result<()> {
    let Some(text) = mib else {
        return Ok(());
    };
    let n = text
        .trim()
        .parse::<i64>()
        .ok()
        .filter(|n| (1..=config::MAX_MEMORY_BUDGET_MIB).contains(n))
        .ok_or_else(|| {
            Error::input(format!(
                "'{}'; allowed: a whole number of MiB from 1 to {}",
                crate::error::clip(text),
                config::MAX_MEMORY_BUDGET_MIB
            ))
            .at("--memory-budget")
        })?;
    desc.texture.memory_budget = (n as u64) << 20;
    Ok(())
}

/// The order `render` takes its frames in (`--order`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    Ascending,
    Binary,
}

/// Parses `--order` (`ascending` or `binary`; default ascending).
pub fn parse_order(text: Option<&str>) -> Result<Order> {
    match text.map(str::trim) {
        None | Some("ascending") => Ok(Order::Ascending),
        Some("binary") => Ok(Order::Binary),
        Some(other) => Err(Error::input(format!(
            "{:?} is not an order; allowed: \"ascending\", or \"binary\" (the first frame, the last, the middle, then the quarters, ...)",
            crate::error::clip(other)
        ))
        .at("--order")),
    }
}

/// Most worker threads `--threads` accepts (each thread has its own stack).
pub const MAX_THREADS: usize = 256;

/// Applies `--renderer` and `--spp` to `desc`; each bad value is an input error
/// naming its flag.
pub fn apply_render_flags(
    desc: &mut config::SceneDesc,
    renderer: Option<&str>,
    spp: Option<&str>,
) -> Result<()> {
    if let Some(name) = renderer {
        let found = config::RENDERERS.iter().find(|(n, _)| *n == name.trim());
        let Some(&(_, r)) = found else {
            let names: Vec<String> = config::RENDERERS
                .iter()
                .map(|(n, _)| format!("{n:?}"))
                .collect();
            return Err(Error::input(format!(
                "{:?} is not a renderer; allowed: one of {}",
                crate::error::clip(name),
                names.join(", ")
            ))
            .at("--renderer"));
        };
        desc.render.renderer = r;
    }
    if let Some(text) = spp {
        let n = text
            .trim()
            .parse::<u32>()
            .ok()
            .filter(|n| (1..=config::MAX_SPP).contains(n))
            .ok_or_else(|| {
                Error::input(format!(
                    "'{}'; allowed: a whole number of samples per pixel from 1 to {}",
                    crate::error::clip(text),
                    config::MAX_SPP
                ))
                .at("--spp")
            })?;
        desc.render.spp = n;
    }
    Ok(())
}

/// Runs the command line; returns the process exit code (0, or 3 for `status` of a
/// shot that is not complete), or the error that carries it.
pub fn run(cli: Cli) -> Result<i32> {
    global_pool(&cli.command)?;
    match cli.command {
        Command::Render(args) => render(args),
        Command::Inspect(args) => inspect(args),
        Command::Study(args) => study(args),
        Command::Select(args) => select(args),
        Command::Export(args) => crate::export::export(args),
        Command::Preview(args) => crate::preview::preview(args),
        Command::Status(args) => {
            return Ok(if crate::status::status(&args)? {
                0
            } else {
                crate::status::INCOMPLETE
            })
        }
    }
    .map(|()| 0)
}

/// The worker threads to use: `--threads` if given, else `RAYON_NUM_THREADS` if set
/// (rayon's own variable, checked here so that it cannot pass the limit), else one
/// per core; each at most [`MAX_THREADS`]. A bad value is an input error naming the
/// flag or the variable.
pub fn thread_count(flag: Option<&str>, env: Option<&str>) -> Result<usize> {
    let check = |text: &str, what: &str, zero_is_default: bool| -> Result<Option<usize>> {
        let n = text.trim().parse::<usize>().ok();
        match n {
            Some(0) if zero_is_default => Ok(None),
            Some(n) if (1..=MAX_THREADS).contains(&n) => Ok(Some(n)),
            _ => Err(Error::input(format!(
                "'{}' threads; allowed: a whole number from 1 to {MAX_THREADS}",
                crate::error::clip(text)
            ))
            .at(what)),
        }
    };
    if let Some(text) = flag {
        if let Some(n) = check(text, "--threads", false)? {
            return Ok(n);
        }
    }
    if let Some(text) = env {
        if let Some(n) = check(text, "RAYON_NUM_THREADS (environment variable)", true)? {
            return Ok(n);
        }
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Ok(cores.min(MAX_THREADS))
}

/// The location of an error about the default output folder `out/NAME`: the key
/// that names it, as no `--out` was given.
fn default_out_flag(name_key: &str) -> String {
    format!("{name_key} (the default --out folder, out/NAME)")
}

/// Checks `--threads` (and `RAYON_NUM_THREADS`) and runs `f` on a pool of exactly
/// the count checked: the global pool when it has that many threads (as [`run`]
/// makes it), else a pool of its own.
fn in_pool<T: Send>(threads: Option<&str>, f: impl FnOnce() -> T + Send) -> Result<T> {
    let n = thread_count(threads, std::env::var("RAYON_NUM_THREADS").ok().as_deref())?;
    if rayon::current_num_threads() == n {
        return Ok(f());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| Error::input(format!("cannot start {n} threads: {e}")).at("--threads"))?;
    Ok(pool.install(f))
}

/// Makes rayon's global pool with the checked count (`--threads` of the command,
/// else `RAYON_NUM_THREADS`, else one per core), before anything else uses it:
/// `RAYON_NUM_THREADS` beyond [`MAX_THREADS`] is refused rather than obeyed.
fn global_pool(command: &Command) -> Result<()> {
    let flag = match command {
        Command::Render(a) => a.threads.as_deref(),
        Command::Study(a) => a.run.threads.as_deref(),
        Command::Select(a) => a.run.threads.as_deref(),
        _ => None,
    };
    let n = thread_count(flag, std::env::var("RAYON_NUM_THREADS").ok().as_deref())?;
    // Already made (a library caller's own): theirs stands, and `in_pool` makes
    // one of the count checked.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
    Ok(())
}

fn study(args: StudyArgs) -> Result<()> {
    // Step 1: the study file, its scene and every point's scene, checked.
    let study = config::study::load_study(&args.config)?;
    let farm = study_farm(&args)?;
    // Step 2: run.
    sweep(
        &args.run,
        farm,
        (crate::study::default_out(&study), "study.name"),
        |o| crate::study::run(&study, o),
        |o| o.summary(),
    )
}

/// `study --shard`, `--claim` and `--lease`, checked.
fn study_farm(args: &StudyArgs) -> Result<Option<crate::study::StudyFarm>> {
    let lease = args
        .lease
        .as_deref()
        .map(crate::farm::parse_lease)
        .transpose()?
        .unwrap_or(crate::farm::DEFAULT_LEASE);
    let farm = match (&args.shard, args.claim) {
        (Some(_), true) => {
            return Err(Error::input(
                "cannot be used with --shard: claims share the points among whichever workers run; allowed: --claim, or --shard I/N|auto",
            )
            .at("--claim"))
        }
        (Some(text), false) => Some(crate::study::StudyFarm::Shard(
            crate::farm::resolve_shard(crate::farm::parse_shard(text)?, &|name| {
                std::env::var(name).ok()
            })?,
        )),
        (None, true) => Some(crate::study::StudyFarm::Claim(lease)),
        (None, false) => None,
    };
    if farm.is_some() && args.run.fresh {
        return Err(Error::input(
            "cannot be used with --shard or --claim: the workers of a farm keep each other's points; allowed: a new --out folder for a fresh start",
        )
        .at("--fresh"));
    }
    Ok(farm)
}

fn select(args: SelectArgs) -> Result<()> {
    // Step 1: the selection file, every study it makes and every point, checked.
    let desc = config::select::load_select(&args.config)?;
    // Step 2: run every study, then choose.
    sweep(
        &args.run,
        None,
        (crate::study::select::default_out(&desc), "select.name"),
        |o| crate::study::select::run(&desc, o),
        |o| o.summary(),
    )
}

/// Runs a study or a selection with the shared flags, into `--out` or `default_out`,
/// and prints its summary.
fn sweep<T: Send>(
    flags: &SweepFlags,
    farm: Option<crate::study::StudyFarm>,
    (default_out, name_key): (PathBuf, &str),
    run: impl FnOnce(&crate::study::StudyOptions) -> Result<T> + Send,
    summary: impl Fn(&T) -> String,
) -> Result<()> {
    let (out_dir, flag) = match &flags.out {
        Some(dir) => (dir.clone(), "--out".to_string()),
        None => (default_out, default_out_flag(name_key)),
    };
    crate::output::check_out_folder(&out_dir, &flag)?;

    let options = crate::study::StudyOptions {
        out_dir,
        progress: !flags.quiet,
        fresh: flags.fresh,
        farm,
    };
    let outcome = in_pool(flags.threads.as_deref(), || run(&options))??;
    if !flags.quiet {
        eprintln!("{}", summary(&outcome));
    }
    Ok(())
}

fn inspect(args: InspectArgs) -> Result<()> {
    // Step 1: check everything the user gave before anything is built or written.
    let mut desc = config::load_with(&args.config, &args.set)?;
    apply_memory_budget(&mut desc, args.memory_budget.as_deref())?;
    let levels = desc.texture.resolution.trailing_zeros() + 1;
    let options = InspectOptions {
        orientations: args
            .orientations
            .as_deref()
            .map(parse_orientations)
            .transpose()?,
        levels: args
            .levels
            .as_deref()
            .map(|l| parse_levels(l, levels))
            .transpose()?,
        write: args.write.clone(),
        progress: !args.quiet,
    };
    check_options(&desc, &options)?;
    // Step 2: build, measure, write; then print.
    let report = crate::inspect::inspect(&desc, &options).map_err(|e| e.in_file(&args.config))?;
    let mut out = std::io::stdout().lock();
    // A closed stdout (`| head`) ends the output, not the program.
    let _ = writeln!(out, "{}", report.tables());
    let _ = writeln!(out, "{}", report.summary());
    Ok(())
}

fn render(args: RenderArgs) -> Result<()> {
    let start = Instant::now();
    // Step 1: check everything the user gave before anything is written.
    // `--format` is `output.format`, checked with the whole config (its channels and
    // name pattern) as the key in the file would be.
    let format: Vec<(&str, String)> = args
        .format
        .iter()
        .map(|f| ("--format", format!("output.format={:?}", f.trim())))
        .collect();
    let mut desc = config::load_with_flags(&args.config, &args.set, &format)?;
    apply_render_flags(&mut desc, args.renderer.as_deref(), args.spp.as_deref())?;
    apply_memory_budget(&mut desc, args.memory_budget.as_deref())?;
    let mut frames: Vec<u32> = match &args.frames {
        Some(f) => parse_frame_list(f, desc.output.first_frame, desc.output.frames)?,
        None => (0..desc.output.frames).collect(),
    };
    if parse_order(args.order.as_deref())? == Order::Binary {
        frames = crate::frames::binary_order(&frames);
    }
    if args.claim && args.shard.is_some() {
        return Err(Error::input(
            "cannot be used with --shard: claims share the frames among whichever workers run; allowed: --claim, or --shard I/N|auto",
        )
        .at("--claim"));
    }
    if let Some(text) = &args.shard {
        let shard = crate::farm::resolve_shard(crate::farm::parse_shard(text)?, &|name| {
            std::env::var(name).ok()
        })?;
        frames = shard.select(&frames);
    }
    let lease = args
        .lease
        .as_deref()
        .map(crate::farm::parse_lease)
        .transpose()?
        .unwrap_or(crate::farm::DEFAULT_LEASE);
    let (out_dir, flag) = match &args.out {
        Some(dir) => (dir.clone(), "--out".to_string()),
        None => (
            PathBuf::from("out").join(&desc.name),
            default_out_flag("scene.name"),
        ),
    };
    crate::output::check_out_folder(&out_dir, &flag)?;
    crate::output::check_frame_paths(&out_dir, &desc, &frames, &flag)?;

    let plan = crate::output::plan(&out_dir, &desc, args.resume || args.claim, args.force)
        .map_err(|e| e.at(&flag))?;
    let progress_mode = Mode::detect(args.quiet);

    // Step 2: build the scene and render, once per method the config names.
    // Every method's scene is built (and checked) before the first frame is written.
    in_pool(args.threads.as_deref(), || {
        let mut scenes = Vec::new();
        for &method in &desc.texture.methods {
            let scene_start = Instant::now();
            let mut desc = desc.clone();
            desc.texture.method = method;
            let scene = Scene::new(&desc).map_err(|e| e.in_file(&args.config))?;
            scenes.push((scene, scene_start.elapsed()));
        }
        // Step 3: claim the folder and clear what a killed run left, then render.
        std::fs::create_dir_all(&out_dir).map_err(|e| Error::io(&out_dir, &e))?;
        let stale = crate::output::remove_stale_temps(&out_dir, &desc.output, lease)?;
        plan.put_marker()?;
        let resume = (args.resume || args.claim).then_some(&plan);
        let claims = if args.claim {
            Some(crate::farm::Claims::new(&out_dir, lease)?)
        } else {
            None
        };
        let mut written = Vec::new();
        for (i, (scene, setup)) in scenes.into_iter().enumerate() {
            let scene_start = Instant::now() - setup;
            let label = if desc.texture.methods.len() > 1 {
                format!(
                    "{} ({})",
                    desc.name,
                    config::method_name(scene.desc.texture.method)
                )
            } else {
                desc.name.clone()
            };
            // The bar moves a row at a time: frames times rows.
            let rows = scene.camera.height as u64;
            let bar = Progress::new(
                progress_mode,
                frames.len() as u64 * rows,
                "{prefix} [{bar:30}] {msg}  {elapsed} elapsed, {eta} left",
                format!("rendering {label}"),
            );
            bar.message(format!("0/{} frames", frames.len()));
            let progress = |event: Event| match event {
                Event::Row => bar.inc(1),
                Event::Frame {
                    number,
                    done,
                    total,
                    seconds,
                    path,
                    kept,
                } => {
                    bar.message(format!("{done}/{total} frames"));
                    if kept {
                        bar.inc(rows);
                    }
                    let what = if kept { "complete, kept" } else { "" };
                    bar.line(&format!(
                        "frame {number} ({done}/{total}) {seconds:.2} s{}{what} -> {}",
                        if kept { ", " } else { "" },
                        path.display()
                    ));
                }
            };
            let result = render_sequence(
                &scene,
                &SequenceOptions {
                    frames: frames.clone(),
                    out_dir: &out_dir,
                    progress: &progress,
                    resume,
                    claims: claims.as_ref(),
                },
            );
            bar.finish();
            let mut summary = result?;
            summary.claimed = args.claim;
            if i == 0 {
                summary.stale_removed = stale;
            }
            written.append(&mut summary.written);
            summary.setup = setup;
            summary.total = scene_start.elapsed();
            if !args.quiet {
                eprintln!("{}", summary.report(&label));
            }
        }
        if let Some(c) = &claims {
            c.tidy();
        }
        // Step 4: the frames this run wrote are this scene's now.
        crate::output::trust_written(&out_dir, plan.marker.hash, &written)?;
        // Step 5: with `output.preview`, the GIF and the sheet once the shot is whole.
        if desc.output.preview {
            let all = (0..desc.output.frames).all(|k| {
                desc.texture.methods.iter().all(|&m| {
                    let mut d = desc.clone();
                    d.texture.method = m;
                    out_dir
                        .join(crate::output::scene_frame_file_name(&d, k))
                        .exists()
                })
            });
            if all {
                let summary = crate::preview::write_previews(
                    &out_dir,
                    &out_dir.join("preview.gif"),
                    &out_dir.join("sheet.png"),
                    None,
                    320,
                )?;
                if !args.quiet {
                    eprintln!("{}", summary.report());
                }
            }
        }
        if !args.quiet && desc.texture.methods.len() > 1 {
            eprintln!(
                "all {} methods in {:.2} s",
                desc.texture.methods.len(),
                start.elapsed().as_secs_f64()
            );
        }
        Ok(())
    })?
}

/// An error of the argument parser as one line (exit code 2): the flag or argument,
/// what is wrong, a did-you-mean for a mistyped flag or command, and where the
/// allowed ones are listed; clap's own usage block and tips (one of which, `use '--
/// -1'`, would mislead: values may start with `-`) are left out.
pub fn usage_error(e: &clap::Error) -> String {
    use clap::error::{ContextKind as C, ContextValue as V, ErrorKind as K};
    let get = |k: C| -> Option<String> {
        match e.get(k)? {
            V::String(s) => Some(s.clone()),
            V::Strings(v) => Some(v.join(", ")),
            V::StyledStr(s) => Some(s.to_string()),
            V::StyledStrs(v) => Some(
                v.iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            ),
            V::Number(n) => Some(n.to_string()),
            _ => None,
        }
    };
    // `snowfall render` from "Usage: snowfall render [OPTIONS] <CONFIG>".
    let command = get(C::Usage)
        .and_then(|u| {
            let words: Vec<&str> = u
                .split_whitespace()
                .skip_while(|w| *w != "snowfall")
                .take_while(|w| !w.starts_with(['[', '<', '-']))
                .collect();
            (!words.is_empty()).then(|| words.join(" "))
        })
        .unwrap_or_else(|| "snowfall".to_string());
    let help = format!("see {command} --help");
    // "--threads <N>" names the flag "--threads".
    let flag = |a: &str| a.split_whitespace().next().unwrap_or(a).to_string();
    let clipped = |s: &str| crate::error::clip(s);
    let message = match e.kind() {
        K::UnknownArgument => {
            let arg = get(C::InvalidArg).unwrap_or_default();
            let what = if arg.starts_with('-') {
                format!("{}: unknown flag", clipped(&arg))
            } else {
                format!("'{}': unexpected argument", clipped(&arg))
            };
            match get(C::SuggestedArg) {
                Some(s) => format!("{what}; did you mean '{}'? ({help})", flag(&s)),
                None => format!("{what}; allowed: the flags {help} lists"),
            }
        }
        K::InvalidSubcommand => {
            let arg = get(C::InvalidSubcommand).unwrap_or_default();
            let what = format!("'{}' is not a command", clipped(&arg));
            match get(C::SuggestedSubcommand) {
                Some(s) => format!("{what}; did you mean '{s}'? ({help})"),
                None => format!("{what}; allowed: the commands {help} lists"),
            }
        }
        K::InvalidValue | K::ValueValidation => {
            let arg = flag(&get(C::InvalidArg).unwrap_or_default());
            let value = get(C::InvalidValue).unwrap_or_default();
            if value.is_empty() {
                format!("{arg}: needs a value; {help}")
            } else {
                let mut m = format!("{arg}: '{}' is not allowed", clipped(&value));
                if let Some(valid) = get(C::ValidValue) {
                    m += &format!("; allowed: {valid}");
                } else if let Some(source) = std::error::Error::source(e) {
                    m += &format!(" ({source}); {help}");
                } else {
                    m += &format!("; {help}");
                }
                m
            }
        }
        K::MissingRequiredArgument => {
            let args = get(C::InvalidArg).unwrap_or_default();
            format!("missing {args}; {help}")
        }
        K::MissingSubcommand => {
            format!("a command is needed; allowed: the commands {help} lists")
        }
        _ => {
            // Any other: clap's first line and its tips, on one line.
            let text = e.render().to_string();
            let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
            let first = lines
                .next()
                .unwrap_or("bad arguments")
                .trim_start_matches("error: ")
                .to_string();
            let tips: Vec<&str> = lines
                .filter_map(|l| l.strip_prefix("tip: "))
                .filter(|t| !t.contains("use '--"))
                .collect();
            let mut m = clipped_line(&first);
            for t in tips {
                m += &format!("; {t}");
            }
            format!("{m}; {help}")
        }
    };
    message.replace(['\n', '\r'], " ")
}

/// A line of clap's, cut to a few echoes' length (it may quote a long argument).
fn clipped_line(line: &str) -> String {
    crate::error::clip_to(line, 4 * crate::error::MAX_ECHO)
}
