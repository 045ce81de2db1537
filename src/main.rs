//! The `endobridge` command line (clap): it parses and dispatches; each subcommand lives in
//! its own module under `cli/`.

mod cli;

use clap::{Parser, Subcommand};
use cli::*;

#[derive(Parser)]
#[command(
    name = "endobridge",
    version,
    about = "Hardware-in-the-loop core for endoscopy training simulators"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the rig link alone (no scene yet): handshake, supervision, calibration, and a
    /// zero-force Contact for every sample; prints the link's counters and host latency.
    Rig(RigArgs),
    /// Run the daemon: load (or bake) the scene, serve the rig, answer every sample with
    /// contact and force, publish poses to the frame loop; until SIGTERM or SIGINT.
    Run {
        /// Daemon configuration (see systemd/endobridge.toml).
        #[arg(long)]
        config: PathBuf,
        /// Use this serial device instead of the configured one (e.g. a simulator's pty).
        #[arg(long)]
        device: Option<String>,
        /// Stop after this many seconds.
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Measure the gallery's views of a scene as gastroscopy photographs are measured (colour,
    /// saturation, highlights, fine contrast, blown-out share, depth), against the real
    /// photographs' ranges and, with --photos, against folders of photographs.
    Look {
        /// The scene: `phantom` (the built-in one), a scene file (.toml), a mesh or a baked
        /// .ebscene.
        #[arg(long, default_value = "phantom")]
        scene: String,
        /// Write each view's frame here (a directory that exists), to look at beside real ones.
        #[arg(long)]
        frames: Option<PathBuf>,
        /// A folder of photographs (.jpg, .png) to measure the same way (repeatable).
        #[arg(long)]
        photos: Vec<PathBuf>,
        /// Write every figure as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 512)]
        height: u32,
    },
    /// Render the gallery: fixed, captioned views of the phantom (oesophagus, Z-line, stomach
    /// with folds, the body down its lumen, antrum and pylorus, retroflexion, mucous, the
    /// duodenal bulb, red-out), of the lesions case, of the moving case (distension, peristalsis, the smeared
    /// lens, the gastric lake) and of each --mesh.
    Gallery {
        /// The picture to write.
        #[arg(long, default_value = "docs/gallery.png")]
        out: PathBuf,
        /// A real mesh to show as well (repeatable), e.g. ../shared/data/bodyparts3d/FMA7148_Stomach.obj.
        #[arg(long)]
        mesh: Vec<PathBuf>,
        /// Size of each view.
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 512)]
        height: u32,
    },
    /// Render what the scope camera sees at one pose, headless, to a PNG.
    Render {
        /// A scene file, a mesh, a baked cache (.ebscene) or `phantom`.
        #[arg(long, default_value = "phantom")]
        scene: String,
        /// Phantom size (for `phantom`).
        #[arg(long)]
        triangles: Option<usize>,
        /// Insertion depth along the centre line.
        #[arg(long, default_value_t = 100.0, allow_negative_numbers = true)]
        insertion_mm: f64,
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        roll_deg: f64,
        /// Up/down knob (up positive; limits up 210°, down 90°).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        ud_deg: f64,
        /// Left/right knob (right positive; limits ±100°).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        lr_deg: f64,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 512)]
        height: u32,
        /// How red-out is decided: whole-buffer (§4.6), centre2x2 (§5.2) or cpu (contact).
        #[arg(long, default_value = "whole-buffer")]
        redout: String,
        /// §5.1's vertex layout: one-pass or two-pass.
        #[arg(long, default_value = "two-pass")]
        layout: String,
        /// Draw the tissue at this fraction of the width and height (0.1 to 1) and scale it
        /// up, as the daemon's dynamic resolution does on a slow machine.
        #[arg(long, default_value_t = 1.0)]
        render_scale: f64,
        #[arg(long, default_value = "frame.png")]
        out: PathBuf,
    },
    /// Validate a daemon configuration, its calibration and its scene; exit 1 on errors.
    CheckConfig { file: PathBuf },
    /// Replay a recorded session (MCAP, or a raw .bin stream at 1 kHz) through the real
    /// decoder, supervisor, calibration, kinematics and contact model, on the recording's
    /// clock: as fast as possible, or at recorded speed.
    Replay {
        file: PathBuf,
        /// The daemon configuration whose scene, scope and force law to use (default: the
        /// built-in one, the phantom).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Keep the recorded pace instead of running as fast as possible.
        #[arg(long)]
        realtime: bool,
        /// Render the session to a PNG sequence here, with a contact sheet (contact_sheet.png).
        #[arg(long)]
        frames: Option<PathBuf>,
        /// One frame per this much session time.
        #[arg(long, default_value_t = 100)]
        frame_every_ms: u64,
        #[arg(long, default_value_t = 480)]
        width: u32,
        #[arg(long, default_value_t = 384)]
        height: u32,
        /// Write a copy to open in Foxglove (an .mcap): the received bytes, the samples and
        /// the answers, and the scope's tip, tube and force, the wall and (with --camera-hz)
        /// the camera in Foxglove's well-known schemas; `replay` and `report` read it too.
        #[arg(long)]
        export: Option<PathBuf>,
        /// With --export: the scope, tube and force this often (Hz of session time).
        #[arg(long, default_value_t = 30.0)]
        export_hz: f64,
        /// With --export: the camera rendered (at --width × --height) and stored as JPEG this
        /// often (Hz of session time; 0: no camera).
        #[arg(long, default_value_t = 0.0)]
        camera_hz: f64,
    },
    /// Assess recorded sessions: for each recording (MCAP, or a raw .bin stream at 1 kHz), the
    /// page a trainer reads (PNG, HTML: seen and missed mucosa on the unwrapped stomach and
    /// oesophagus, the timeline, the numbers with their definitions) and JSON for tools, named
    /// after the recording; over a directory, or several recordings, also a summary table
    /// (CSV) of every session. A report newer than its recording, made with the same
    /// sampling, is reused for the table. Exit 1 if any recording could not be assessed.
    Report {
        /// Recordings, or directories of them (their .mcap and .bin files).
        #[arg(required = true)]
        paths: Vec<PathBuf>,
        /// Where the reports go (default: beside each recording).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The summary table (CSV) here, `-` for stdout (default: summary.csv in --out, or in
        /// the first directory given, when there is more than one recording or a directory).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// The daemon configuration whose scene, scope and force law to use (default: the
        /// built-in one, the phantom).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Views of the ID buffer per second of session time (0: no coverage, the other
        /// numbers only).
        #[arg(long, default_value_t = endobridge::assess::run::Options::default().fps, allow_negative_numbers = true)]
        fps: f64,
        /// The ID buffer's size in pixels.
        #[arg(long, default_value_t = endobridge::assess::run::Options::default().width)]
        id_width: u32,
        #[arg(long, default_value_t = endobridge::assess::run::Options::default().height)]
        id_height: u32,
        /// Assess again even where an up-to-date report exists.
        #[arg(long)]
        force: bool,
    },
    /// Bake the built-in phantom and write its cache, stats, textures and preview pictures.
    #[cfg(feature = "demo")]
    Demo {
        /// Folder for everything the demo writes.
        #[arg(long, default_value = "demo-out")]
        out: PathBuf,
        /// Phantom size in triangles.
        #[arg(long, default_value_t = 100_000)]
        triangles: usize,
        /// Show the tour in a fullscreen window instead of rendering it headless (a build
        /// with `--features window`, and a display).
        #[arg(long)]
        window: bool,
        /// The window's monitor, by name or index (with --window).
        #[arg(long)]
        monitor: Option<String>,
    },
    /// Bake a scene (TOML), a mesh (OFF, OBJ, STL, ESFF) or `phantom` into a scene cache.
    Bake {
        /// Scene file, mesh file, or `phantom` for the built-in scene.
        input: String,
        /// The cache to write (default: the input's name with `.ebscene`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write the bake statistics as JSON here.
        #[arg(long)]
        stats: Option<PathBuf>,
        /// Override the phantom's triangle count.
        #[arg(long)]
        triangles: Option<usize>,
        /// Also write a picture of the patches (PNG) here.
        #[arg(long)]
        preview: Option<PathBuf>,
        /// Also write the baked vertices as ESFF (thesis A.2, vertex layout of B.1) here.
        #[arg(long)]
        esff: Option<PathBuf>,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    // the demo's table is for people: only warnings in between
    #[cfg(feature = "demo")]
    let quiet = matches!(cli.command, Command::Demo { .. });
    #[cfg(not(feature = "demo"))]
    let quiet = false;
    // a report's replay logs the recording's own link events (stale, resynchronised): what
    // matters of them is in the report
    let reporting = matches!(cli.command, Command::Report { .. });
    let _logs = endobridge::service::init_logs(if reporting {
        tracing::Level::ERROR
    } else if quiet {
        tracing::Level::WARN
    } else {
        tracing::Level::INFO
    });
    match cli.command {
        Command::Rig(args) => serve_rig(args)?,
        Command::Replay {
            file,
            config,
            realtime,
            frames,
            frame_every_ms,
            width,
            height,
            export,
            export_hz,
            camera_hz,
        } => replay(
            &file,
            config.as_deref(),
            realtime,
            frames.map(|d| (d, frame_every_ms.max(1), width, height)),
            export.map(|out| ExportArgs {
                out,
                scene_hz: export_hz,
                camera_hz,
                size: (width, height),
            }),
        )?,
        Command::Run {
            config,
            device,
            seconds,
        } => run_daemon(&config, device, seconds)?,
        Command::CheckConfig { file } => check_config(&file)?,
        Command::Report {
            paths,
            out,
            csv,
            config,
            fps,
            id_width,
            id_height,
            force,
        } => report(ReportArgs {
            paths,
            out,
            csv,
            config,
            options: endobridge::assess::run::Options {
                fps,
                width: id_width,
                height: id_height,
            },
            force,
        })?,
        Command::Gallery {
            out,
            mesh,
            width,
            height,
        } => gallery(&out, &mesh, (width, height))?,
        Command::Look {
            scene,
            frames,
            photos,
            json,
            width,
            height,
        } => look(LookArgs {
            scene: &scene,
            size: (width, height),
            frames: frames.as_deref(),
            photos: &photos,
            json: json.as_deref(),
        })?,
        Command::Render {
            scene,
            triangles,
            insertion_mm,
            roll_deg,
            ud_deg,
            lr_deg,
            width,
            height,
            redout,
            layout,
            render_scale,
            out,
        } => render_one(
            &scene,
            triangles,
            endobridge::rig::calibration::ScopeInput {
                insertion_mm,
                roll_rad: roll_deg.to_radians(),
                bend_ud_rad: ud_deg.to_radians(),
                bend_lr_rad: lr_deg.to_radians(),
                buttons: 0,
            },
            (width, height, render_scale),
            (&redout, &layout),
            &out,
        )?,
        Command::Bake {
            input,
            out,
            stats,
            triangles,
            preview: pic,
            esff,
        } => bake(input, out, stats, triangles, pic, esff)?,
        #[cfg(feature = "demo")]
        Command::Demo {
            out,
            triangles,
            window,
            monitor,
        } => demo(out, triangles, window, monitor)?,
    }
    Ok(())
}
