//! `endobridge report`: recordings into assessments (issue 14): a page (PNG, HTML) and JSON per
//! session, and over a directory the summary table (CSV) of every session.

use super::*;
use endobridge::assess::{Assessment, page, run};

pub(crate) struct ReportArgs {
    pub paths: Vec<PathBuf>,
    pub out: Option<PathBuf>,
    pub csv: Option<PathBuf>,
    pub config: Option<PathBuf>,
    pub options: run::Options,
    pub force: bool,
}

/// The recordings a path names: itself, or a directory's `.mcap` and `.bin` files (sorted).
fn recordings(p: &Path) -> Result<Vec<PathBuf>> {
    if !p.is_dir() {
        if !p.exists() {
            bail!("{}: no such file or directory", p.display());
        }
        return Ok(vec![p.to_path_buf()]);
    }
    let mut out: Vec<PathBuf> = std::fs::read_dir(p)
        .with_context(|| format!("{}: cannot list", p.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|f| {
            f.is_file()
                && matches!(
                    f.extension().and_then(|e| e.to_str()),
                    Some("mcap") | Some("bin")
                )
        })
        .collect();
    out.sort();
    if out.is_empty() {
        eprintln!(
            "warning: {}: no recordings (.mcap, .bin) in it",
            p.display()
        );
    }
    Ok(out)
}

/// A report already written for `rec` with these options, newer than the recording: reused
/// for the summary instead of assessing again (so a batch that wrote the reports one process
/// per recording gets its table from one more run over the directory).
fn fresh(
    rec: &Path,
    json: &Path,
    o: &run::Options,
    (scene, params): (&str, Option<endobridge::assess::Params>),
) -> Option<Assessment> {
    let made = std::fs::metadata(json).ok()?.modified().ok()?;
    let recorded = std::fs::metadata(rec).ok()?.modified().ok()?;
    if made < recorded {
        return None;
    }
    let a: Assessment = serde_json::from_slice(&std::fs::read(json).ok()?).ok()?;
    // the report of this recording, not of another of the same name
    if Path::new(&a.file).file_name() != rec.file_name() {
        return None;
    }
    let s = a.sampling;
    let coverage = s.width > 0 || o.fps == 0.0;
    (a.scene_hash == scene
        && params.is_none_or(|p| p == a.params)
        && coverage
        && s.fps == o.fps
        && s.width == o.width
        && s.height == o.height)
        .then_some(a)
}

fn summary(a: &Assessment) -> String {
    let seen = |k: &str| page::pct(a, k);
    let py = a
        .landmarks
        .pylorus_s
        .map_or("not reached".into(), |t| format!("at {t:.1} s"));
    format!(
        "{:.1} s; seen: oesophagus {}, stomach {}; pylorus {py}; retroflexion {}; red-out {}; max force {:.2} N{}",
        a.time.total_s,
        seen("oesophagus"),
        seen("stomach"),
        if a.retroflexion.done {
            "done"
        } else {
            "not done"
        },
        a.time
            .redout_s
            .map_or("not measured".into(), |r| format!("{r:.1} s")),
        a.forces.max_n,
        if a.complete { "" } else { "; INCOMPLETE" }
    )
}

/// Where a recording's report goes: `--out`, else beside it.
fn out_dir(args: &ReportArgs, rec: &Path) -> PathBuf {
    args.out
        .clone()
        .or_else(|| rec.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

/// A line on stdout (on stderr when the table goes to stdout), between the bar's redraws
/// (printed when the bar is hidden too).
fn say(bar: &indicatif::ProgressBar, line: String) {
    if TABLE_ON_STDOUT.load(std::sync::atomic::Ordering::Relaxed) {
        bar.suspend(|| eprintln!("{line}"));
    } else {
        bar.suspend(|| println!("{line}"));
    }
}

static TABLE_ON_STDOUT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

pub(crate) fn report(args: ReportArgs) -> Result<()> {
    use endobridge::service::config::DaemonConfig;
    let mut all: Vec<PathBuf> = Vec::new();
    let mut dir_given: Option<PathBuf> = None;
    for p in &args.paths {
        if p.is_dir() && dir_given.is_none() {
            dir_given = Some(p.clone());
        }
        all.extend(recordings(p)?);
    }
    let o = args.options;
    if !(o.fps.is_finite() && (0.0..=1000.0).contains(&o.fps)) {
        bail!("--fps {} must be in 0..1000 views a second", o.fps);
    }
    for (k, v) in [("--id-width", o.width), ("--id-height", o.height)] {
        if !(1..=4096).contains(&v) {
            bail!("{k} {v} must be 1 to 4096 pixels");
        }
    }
    if let Some(d) = args.out.as_ref().filter(|d| d.exists() && !d.is_dir()) {
        bail!("--out {}: is a file, not a directory", d.display());
    }
    if all.is_empty() {
        bail!("no recordings to assess");
    }
    TABLE_ON_STDOUT.store(
        args.csv.as_ref().is_some_and(|c| c.as_os_str() == "-"),
        std::sync::atomic::Ordering::Relaxed,
    );
    // two recordings whose reports would have one name
    let mut names = std::collections::BTreeMap::new();
    for rec in &all {
        let dir = out_dir(&args, rec);
        let [json, ..] = page::report_paths(rec, &dir);
        if let Some(other) = names.insert(json.clone(), rec.clone()) {
            bail!(
                "{} and {} would both be reported as {}: rename one, or report them to different --out folders",
                other.display(),
                rec.display(),
                json.display()
            );
        }
    }
    let cfg = match &args.config {
        Some(p) => DaemonConfig::load(p)?,
        None => DaemonConfig::builtin(),
    };
    // the scene's hash, without loading it: a stored report is reused only for this scene
    let scene = format!(
        "{:016x}",
        endobridge::load::scene_hash(&cfg).with_context(|| format!("the scene of {}", cfg.name))?
    );
    // the scene and the ID buffer, loaded once, only when something needs assessing
    let mut assessing: Option<run::Assessing> = None;
    let many = all.len() > 1;
    let bar = indicatif::ProgressBar::new(all.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} report [{bar:30.cyan/blue}] {pos}/{len} sessions {msg} {elapsed}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut failed = 0usize;
    for rec in &all {
        let dir = out_dir(&args, rec);
        let [json, ..] = page::report_paths(rec, &dir);
        bar.set_message(
            rec.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        );
        let name = rec.display().to_string();
        let reused = if args.force {
            None
        } else {
            fresh(rec, &json, &o, (&scene, run::thresholds(&cfg)))
        };
        if reused.is_none() && assessing.is_none() {
            // the scene loaded (or baked) once; a scene that fails is the run's error, not a
            // recording's
            let s = run::Assessing::new(cfg.clone(), o)
                .with_context(|| format!("the scene of {}", cfg.name))?;
            say(
                &bar,
                format!(
                    "{}; {}",
                    s.how,
                    match s.adapter() {
                        Some(a) => format!("ID buffer on {a}"),
                        None => s.no_coverage.clone().unwrap_or_default(),
                    }
                ),
            );
            assessing = Some(s);
        }
        let result = match reused {
            Some(a) => Ok((a, None)),
            None => (|| -> Result<(Assessment, Option<[PathBuf; 3]>)> {
                let s = assessing.as_mut().unwrap();
                let a = s.recording(rec, if many { None } else { Some(&bar) })?;
                let paths = page::write_report(&a, &s.anatomy, &a.seen, rec, &dir)?;
                Ok((a, Some(paths)))
            })(),
        };
        match result {
            Ok((a, paths)) => {
                for m in &a.missing {
                    bar.suspend(|| eprintln!("warning: {m}"));
                }
                match paths {
                    Some([j, p, h]) => say(
                        &bar,
                        format!(
                            "report {} ({}, {}): {}",
                            j.display(),
                            p.display(),
                            h.display(),
                            summary(&a)
                        ),
                    ),
                    None => say(
                        &bar,
                        format!("report {} (up to date): {}", json.display(), summary(&a)),
                    ),
                }
                rows.push(page::csv_row(&name, Ok(&a)));
            }
            Err(e) => {
                failed += 1;
                let msg = format!("{e:#}");
                bar.suspend(|| eprintln!("error: {msg}"));
                rows.push(page::csv_row(&name, Err(&msg)));
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    // the table where --csv says, else in --out, the first directory given, or beside the
    // first recording
    let csv = args.csv.clone().or_else(|| {
        (many || dir_given.is_some()).then(|| {
            args.out
                .clone()
                .or(dir_given.clone())
                .or_else(|| all[0].parent().map(Path::to_path_buf))
                .unwrap_or_else(|| PathBuf::from("."))
                .join("summary.csv")
        })
    });
    if let Some(path) = csv {
        let write = |w: Box<dyn std::io::Write>| -> Result<()> {
            let mut w = csv::Writer::from_writer(w);
            w.write_record(page::CSV_COLUMNS)?;
            for r in &rows {
                w.write_record(r)?;
            }
            w.flush()?;
            Ok(())
        };
        if path.as_os_str() == "-" {
            write(Box::new(std::io::stdout()))?;
        } else {
            if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(d)
                    .with_context(|| format!("{}: cannot create", d.display()))?;
            }
            let f = std::fs::File::create(&path)
                .with_context(|| format!("{}: cannot write", path.display()))?;
            write(Box::new(f)).with_context(|| format!("{}: cannot write", path.display()))?;
            println!(
                "summary {} ({} session{}, {} failed)",
                path.display(),
                rows.len(),
                if rows.len() == 1 { "" } else { "s" },
                failed
            );
        }
    }
    if failed > 0 {
        bail!(
            "{failed} of {} recording{} could not be assessed",
            all.len(),
            if all.len() == 1 { "" } else { "s" }
        );
    }
    Ok(())
}
